#include "progress.h"

#include <cstdio>

#include <unistd.h>

namespace loopbound::cli {

Progress::Progress() : enabled_(isatty(STDERR_FILENO) != 0) {}

Progress::~Progress() { clear(); }

void Progress::stage(const std::string& what) {
  if (!enabled_) return;
  // \r + erase-line (ANSI EL): overwrite the previous stage in place.
  std::fprintf(stderr, "\r\033[Kloopbound: %s...", what.c_str());
  std::fflush(stderr);
  lineShown_ = true;
}

void Progress::clear() {
  if (!enabled_ || !lineShown_) return;
  std::fprintf(stderr, "\r\033[K");
  std::fflush(stderr);
  lineShown_ = false;
}

}  // namespace loopbound::cli
