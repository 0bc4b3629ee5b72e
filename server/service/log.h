// The server's diagnostics on stderr, rate-limited. A client that sends bad input in a loop gets
// an error reply every time, but not a log line every time: unbounded, its lines would flood the
// operator's log and, once a pipe that nobody drains is full, block the serving thread itself.
#ifndef ATCSIM_SERVER_SERVICE_LOG_H_
#define ATCSIM_SERVER_SERVICE_LOG_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>

namespace atcsim {

// A token bucket over log lines: `burst` lines at once, `lines_per_s` on average. Lines over the
// budget are counted, and the count is written as one summary line (itself a line of the budget)
// as soon as the budget allows. Thread-safe.
class RateLimitedLog {
 public:
  // Where written lines go, one call per line, without the newline.
  using Sink = std::function<void(const std::string& line)>;

  // lines_per_s <= 0: no limit. The default sink writes to stderr.
  RateLimitedLog(double lines_per_s, double burst, Sink sink = nullptr);

  // Writes `line` at time `now_s` (seconds on any monotonic clock), preceded by the summary of
  // the lines suppressed before it, or counts it as suppressed when the budget is spent.
  void Write(const std::string& line, double now_s);
  // Writes the summary of suppressed lines if there are some and the budget allows: the serve
  // loop calls it so that the end of a flood is reported even when no line follows it.
  void Flush(double now_s);

  // Writes the pending summary, if any, and `line` whatever the budget: for the few lines that
  // must not be lost, such as why the server stops.
  void WriteUnlimited(const std::string& line);
  // Writes the pending summary whatever the budget (at shutdown).
  void FlushUnlimited();

  // Changes the limits; the bucket starts full.
  void SetLimits(double lines_per_s, double burst);
  // Replaces the sink (nullptr: stderr).
  void SetSink(Sink sink);

  // Lines written (summaries not counted) and suppressed since construction.
  int64_t written() const;
  int64_t suppressed() const;

 private:
  // Refills the bucket up to now_s and takes one token if there is one.
  bool TakeToken(double now_s);
  void WriteSummary();

  mutable std::mutex mutex_;
  double lines_per_s_, burst_;
  double tokens_;
  double last_s_ = -1.0;  // no refill yet
  Sink sink_;
  int64_t written_ = 0, suppressed_ = 0;
  int64_t pending_ = 0;  // suppressed since the last summary
  // Mirrors pending_ != 0, so that Flush costs the hot loop one atomic load and no lock.
  std::atomic<bool> has_pending_{false};
};

// The process's log (10 lines per second after a burst of 50 until main sets the flags' values).
RateLimitedLog& ServerLog();

// Writes one printf-formatted line to ServerLog() at the steady clock's time.
void LogF(const char* format, ...) __attribute__((format(printf, 1, 2)));
// The same through WriteUnlimited.
void LogUnlimitedF(const char* format, ...) __attribute__((format(printf, 1, 2)));

// The steady clock in seconds, the time base of LogF.
double LogNowSeconds();

// Routes protobuf's own log messages (such as its line for every string field of invalid UTF-8
// that it parses) through ServerLog(), prefixed "atcsim-server: protobuf". Fatal ones are
// written whatever the budget. Idempotent.
void RouteProtobufLogsToServerLog();

}  // namespace atcsim

#endif  // ATCSIM_SERVER_SERVICE_LOG_H_
