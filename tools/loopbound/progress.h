// Progress on stderr for long runs, shown only when stderr is a terminal (isatty), so that
// logs, pipes and tests see nothing but the final messages.
#pragma once

#include <string>

namespace loopbound::cli {

class Progress {
 public:
  /// Enabled iff stderr is a terminal.
  Progress();
  /// For tests and callers that decide themselves.
  explicit Progress(bool enabled) : enabled_(enabled) {}
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  /// Replaces the current status line with "loopbound: <what>...". O(length).
  void stage(const std::string& what);
  /// Erases the status line (also done by the destructor).
  void clear();

  [[nodiscard]] bool enabled() const { return enabled_; }

 private:
  bool enabled_;
  bool lineShown_ = false;
};

}  // namespace loopbound::cli
