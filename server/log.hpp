// Levelled logging that never blocks the caller: records go into a fixed ring under a
// try-lock and a writer thread prints them; a record that finds the ring busy or full is
// counted as dropped (the count is printed with the next record), never waited for. So
// the control loop may log.
//
// Each line says which module speaks: "craneassist[control] warning: cycle overran ...".
// When stderr is the systemd journal (JOURNAL_STREAM is set), lines carry the syslog
// priority prefix ("<4>") that journald turns into the entry's priority.
#pragma once

#include <cstdarg>
#include <string>

namespace craneassist::server::log {

enum class Level { kDebug = 0, kInfo = 1, kWarning = 2, kError = 3 };
// "debug" | "info" | "warning" | "error"; throws std::invalid_argument otherwise.
Level parseLevel(const std::string& name);

void setLevel(Level level);
// Starts the writer thread (idempotent); without it records are printed synchronously,
// which is what short commands and tests want.
void startWriter();
// Prints what is queued and stops the writer (idempotent).
void stopWriter();

void write(Level level, const char* module, const char* format, ...) __attribute__((format(printf, 3, 4)));

inline constexpr Level kDebug = Level::kDebug;
inline constexpr Level kInfo = Level::kInfo;
inline constexpr Level kWarning = Level::kWarning;
inline constexpr Level kError = Level::kError;

}  // namespace craneassist::server::log
