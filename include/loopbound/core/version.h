#pragma once

#define LOOPBOUND_VERSION_STRING "0.1.0"

namespace loopbound {
/// "0.1.0": the library's version (the CLI prints it for --version).
const char* versionString();
}  // namespace loopbound
