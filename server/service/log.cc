#include "server/service/log.h"

#include <google/protobuf/stubs/logging.h>

#include <algorithm>
#include <chrono>
#include <cstdarg>
#include <cstdio>
#include <vector>

namespace atcsim {
namespace {

void WriteToStderr(const std::string& line) {
  // One write per line, so lines of different threads never interleave.
  std::string text = line;
  text += '\n';
  std::fwrite(text.data(), 1, text.size(), stderr);
  std::fflush(stderr);
}

}  // namespace

RateLimitedLog::RateLimitedLog(double lines_per_s, double burst, Sink sink)
    : lines_per_s_(lines_per_s), burst_(std::max(1.0, burst)), tokens_(burst_) {
  SetSink(std::move(sink));
}

void RateLimitedLog::SetLimits(double lines_per_s, double burst) {
  std::lock_guard<std::mutex> lock(mutex_);
  lines_per_s_ = lines_per_s;
  burst_ = std::max(1.0, burst);
  tokens_ = burst_;
  last_s_ = -1.0;
}

void RateLimitedLog::SetSink(Sink sink) {
  std::lock_guard<std::mutex> lock(mutex_);
  sink_ = sink ? std::move(sink) : Sink(WriteToStderr);
}

bool RateLimitedLog::TakeToken(double now_s) {
  if (lines_per_s_ <= 0) return true;
  if (last_s_ >= 0 && now_s > last_s_) {
    tokens_ = std::min(burst_, tokens_ + (now_s - last_s_) * lines_per_s_);
  }
  if (now_s > last_s_) last_s_ = now_s;  // a clock that steps back refills nothing
  if (tokens_ < 1.0) return false;
  tokens_ -= 1.0;
  return true;
}

void RateLimitedLog::WriteSummary() {
  char text[128];
  std::snprintf(text, sizeof(text), "atcsim-server: %lld log line(s) suppressed (over %g lines/s)",
                static_cast<long long>(pending_), lines_per_s_);
  sink_(text);
  pending_ = 0;
  has_pending_.store(false, std::memory_order_relaxed);
}

void RateLimitedLog::Write(const std::string& line, double now_s) {
  std::lock_guard<std::mutex> lock(mutex_);
  // A summary is a line of the budget too, and comes before the line it precedes.
  bool take = true;
  if (pending_ > 0) {
    take = TakeToken(now_s);
    if (take) WriteSummary();
  }
  if (!take || !TakeToken(now_s)) {
    ++suppressed_;
    ++pending_;
    has_pending_.store(true, std::memory_order_relaxed);
    return;
  }
  sink_(line);
  ++written_;
}

void RateLimitedLog::Flush(double now_s) {
  if (!has_pending_.load(std::memory_order_relaxed)) return;
  std::lock_guard<std::mutex> lock(mutex_);
  if (pending_ > 0 && TakeToken(now_s)) WriteSummary();
}

void RateLimitedLog::WriteUnlimited(const std::string& line) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (pending_ > 0) WriteSummary();
  sink_(line);
  ++written_;
}

void RateLimitedLog::FlushUnlimited() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (pending_ > 0) WriteSummary();
}

int64_t RateLimitedLog::written() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return written_;
}

int64_t RateLimitedLog::suppressed() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return suppressed_;
}

RateLimitedLog& ServerLog() {
  static RateLimitedLog* log = new RateLimitedLog(10.0, 50.0);  // never destroyed: logged at exit
  return *log;
}

double LogNowSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

namespace {

std::string FormatLine(const char* format, va_list args) {
  char small[512];
  va_list again;
  va_copy(again, args);
  const int n = std::vsnprintf(small, sizeof(small), format, args);
  std::string line;
  if (n < 0) {
    line = format;  // an encoding error: the format itself still says what happened
  } else if (static_cast<size_t>(n) < sizeof(small)) {
    line.assign(small, static_cast<size_t>(n));
  } else {
    std::vector<char> big(static_cast<size_t>(n) + 1);
    std::vsnprintf(big.data(), big.size(), format, again);
    line.assign(big.data(), static_cast<size_t>(n));
  }
  va_end(again);
  return line;
}

}  // namespace

void LogF(const char* format, ...) {
  va_list args;
  va_start(args, format);
  const std::string line = FormatLine(format, args);
  va_end(args);
  ServerLog().Write(line, LogNowSeconds());
}

void LogUnlimitedF(const char* format, ...) {
  va_list args;
  va_start(args, format);
  const std::string line = FormatLine(format, args);
  va_end(args);
  ServerLog().WriteUnlimited(line);
}

namespace {

void ProtobufLogHandler(google::protobuf::LogLevel level, const char* filename, int line,
                        const std::string& message) {
  static const char* const kLevels[] = {"info", "warning", "error", "fatal"};
  const int index = std::clamp(static_cast<int>(level), 0, 3);
  std::string text = std::string("atcsim-server: protobuf ") + kLevels[index] + " (" +
                     (filename ? filename : "?") + ":" + std::to_string(line) + "): " + message;
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
  if (level == google::protobuf::LOGLEVEL_FATAL) {
    WriteToStderr(text);  // protobuf aborts next: this line must not be lost to the budget
    return;
  }
  ServerLog().Write(text, LogNowSeconds());
}

}  // namespace

void RouteProtobufLogsToServerLog() { google::protobuf::SetLogHandler(&ProtobufLogHandler); }

}  // namespace atcsim
