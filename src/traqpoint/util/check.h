// Contract checks that throw traqpoint::Error with file:line and the offending values.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace traqpoint {

// Every error the library raises. Messages name the file, flag or tensor at fault.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

namespace internal {
[[noreturn]] void ThrowCheck(const char* file, int line, const std::string& msg);

template <typename... Args>
std::string Concat(const Args&... args) {
  std::ostringstream os;
  (os << ... << args);
  return os.str();
}
}  // namespace internal

}  // namespace traqpoint

// THROW_CHECK(cond, msg...) throws with the stringified condition and a message.
#define THROW_CHECK(cond, ...)                                                       \
  do {                                                                               \
    if (!(cond))                                                                     \
      ::traqpoint::internal::ThrowCheck(                                             \
          __FILE__, __LINE__,                                                        \
          ::traqpoint::internal::Concat("check failed: " #cond " ", ##__VA_ARGS__)); \
  } while (0)

#define THROW_CHECK_OP_(a, b, op, ...)                                              \
  do {                                                                              \
    const auto& va_ = (a);                                                          \
    const auto& vb_ = (b);                                                          \
    if (!(va_ op vb_))                                                              \
      ::traqpoint::internal::ThrowCheck(                                            \
          __FILE__, __LINE__,                                                       \
          ::traqpoint::internal::Concat("check failed: " #a " " #op " " #b " (", va_, \
                                        " vs ", vb_, ") ", ##__VA_ARGS__));         \
  } while (0)

#define THROW_CHECK_EQ(a, b, ...) THROW_CHECK_OP_(a, b, ==, ##__VA_ARGS__)
#define THROW_CHECK_NE(a, b, ...) THROW_CHECK_OP_(a, b, !=, ##__VA_ARGS__)
#define THROW_CHECK_LT(a, b, ...) THROW_CHECK_OP_(a, b, <, ##__VA_ARGS__)
#define THROW_CHECK_LE(a, b, ...) THROW_CHECK_OP_(a, b, <=, ##__VA_ARGS__)
#define THROW_CHECK_GT(a, b, ...) THROW_CHECK_OP_(a, b, >, ##__VA_ARGS__)
#define THROW_CHECK_GE(a, b, ...) THROW_CHECK_OP_(a, b, >=, ##__VA_ARGS__)

// User-facing failure (bad file, bad flag): no file:line, just the message.
#define THROW_USER_ERROR(...) \
  throw ::traqpoint::Error(::traqpoint::internal::Concat(__VA_ARGS__))
