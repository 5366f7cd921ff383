#include "loopbound/core/version.h"

namespace loopbound {
const char* versionString() { return LOOPBOUND_VERSION_STRING; }
}  // namespace loopbound
