// Fallback for machines without GoogleTest: the subset of its API the tests use (TEST, TEST_F,
// EXPECT_*/ASSERT_* with << messages, SCOPED_TRACE, ADD_FAILURE). One ctest entry runs all.
#pragma once

#include <functional>
#include <iostream>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace testing {
class Test {
 public:
  virtual ~Test() = default;
  virtual void SetUp() {}
  virtual void TearDown() {}
  virtual void TestBody() = 0;
};
}  // namespace testing

namespace mini_gtest {

struct Case {
  const char* suite;
  const char* name;
  std::function<testing::Test*()> make;
};
inline std::vector<Case>& registry() {
  static std::vector<Case> r;
  return r;
}
inline int& failures() {
  static int f = 0;
  return f;
}
inline std::vector<std::string>& traces() {
  static std::vector<std::string> t;
  return t;
}
struct Registrar {
  Registrar(const char* s, const char* n, std::function<testing::Test*()> m) {
    registry().push_back({s, n, std::move(m)});
  }
};

template <class T, class = void>
struct Printable : std::false_type {};
template <class T>
struct Printable<T, decltype(void(std::declval<std::ostream&>() << std::declval<const T&>()))>
    : std::true_type {};

template <class T>
std::string show(const T& v) {
  std::ostringstream s;
  if constexpr (std::is_enum<T>::value) {
    s << static_cast<long long>(v);
  } else if constexpr (std::is_same<T, unsigned char>::value || std::is_same<T, signed char>::value) {
    s << static_cast<int>(v);
  } else if constexpr (Printable<T>::value) {
    s << v;
  } else {
    s << "<value>";
  }
  return s.str();
}

struct Message {
  std::ostringstream s;
  template <class T>
  Message& operator<<(const T& v) {
    s << v;
    return *this;
  }
};

struct Failure {
  const char* file;
  int line;
  std::string text;
  void operator=(const Message& m) const {
    ++failures();
    std::cerr << file << ":" << line << ": Failure\n  " << text;
    const std::string extra = m.s.str();
    if (!extra.empty()) std::cerr << "\n  " << extra;
    for (const auto& t : traces()) std::cerr << "\n  trace: " << t;
    std::cerr << "\n";
  }
};

struct Trace {
  explicit Trace(const std::string& t) { traces().push_back(t); }
  ~Trace() { traces().pop_back(); }
};

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wsign-compare"  // as GoogleTest: EXPECT_EQ(int, 1u) is fine
#define MINI_GTEST_OP(name, op) \
  struct name {                 \
    template <class A, class B> \
    bool operator()(const A& a, const B& b) const { return a op b; } \
  };
MINI_GTEST_OP(Eq, ==)
MINI_GTEST_OP(Ne, !=)
MINI_GTEST_OP(Le, <=)
MINI_GTEST_OP(Lt, <)
MINI_GTEST_OP(Ge, >=)
MINI_GTEST_OP(Gt, >)
#undef MINI_GTEST_OP

template <class A, class B, class Op>
std::pair<bool, std::string> cmp(const A& a, const B& b, Op op, const char* ea, const char* eb,
                                 const char* sym) {
  if (op(a, b)) return {true, {}};
  return {false, std::string("Expected: ") + ea + " " + sym + " " + eb + "\n  Actual: " + show(a) +
                     " vs " + show(b)};
}
#pragma GCC diagnostic pop

inline int run_all() {
  int failed_tests = 0;
  for (const auto& c : registry()) {
    const int before = failures();
    std::cout << "[ RUN      ] " << c.suite << "." << c.name << std::endl;
    testing::Test* t = c.make();
    t->SetUp();
    if (failures() == before) t->TestBody();
    t->TearDown();
    delete t;
    const bool ok = failures() == before;
    if (!ok) ++failed_tests;
    std::cout << (ok ? "[       OK ] " : "[  FAILED  ] ") << c.suite << "." << c.name << std::endl;
  }
  const int n = static_cast<int>(registry().size());
  std::cout << (n - failed_tests) << " passed, " << failed_tests << " failed" << std::endl;
  return failed_tests == 0 ? 0 : 1;
}

}  // namespace mini_gtest

#define MINI_GTEST_CLASS(suite, name) suite##_##name##_Test
#define MINI_GTEST_DEFINE(suite, name, base)                                                   \
  class MINI_GTEST_CLASS(suite, name) : public base {                                           \
   public:                                                                                      \
    void TestBody() override;                                                                   \
  };                                                                                            \
  static ::mini_gtest::Registrar suite##_##name##_registrar(                                    \
      #suite, #name, [] { return static_cast<::testing::Test*>(new MINI_GTEST_CLASS(suite, name)); }); \
  void MINI_GTEST_CLASS(suite, name)::TestBody()

#define TEST(suite, name) MINI_GTEST_DEFINE(suite, name, ::testing::Test)
#define TEST_F(fixture, name) MINI_GTEST_DEFINE(fixture, name, fixture)

#define MINI_GTEST_CHECK(pair_expr, on_fail)                                \
  if (auto mini_r_ = (pair_expr); mini_r_.first) {                          \
  } else                                                                    \
    on_fail ::mini_gtest::Failure{__FILE__, __LINE__, mini_r_.second} = ::mini_gtest::Message()

#define MINI_GTEST_BOOL(cond, want, text)                                                  \
  std::pair<bool, std::string>(static_cast<bool>(cond) == (want),                          \
                               std::string("Value of: ") + text + "\n  Expected: " + (want ? "true" : "false"))

#define EXPECT_TRUE(c) MINI_GTEST_CHECK(MINI_GTEST_BOOL(c, true, #c), )
#define EXPECT_FALSE(c) MINI_GTEST_CHECK(MINI_GTEST_BOOL(c, false, #c), )
#define ASSERT_TRUE(c) MINI_GTEST_CHECK(MINI_GTEST_BOOL(c, true, #c), return)
#define ASSERT_FALSE(c) MINI_GTEST_CHECK(MINI_GTEST_BOOL(c, false, #c), return)
#define MINI_CMP(a, b, op, sym, fail) \
  MINI_GTEST_CHECK(::mini_gtest::cmp((a), (b), ::mini_gtest::op{}, #a, #b, sym), fail)
#define EXPECT_EQ(a, b) MINI_CMP(a, b, Eq, "==", )
#define EXPECT_NE(a, b) MINI_CMP(a, b, Ne, "!=", )
#define EXPECT_LE(a, b) MINI_CMP(a, b, Le, "<=", )
#define EXPECT_LT(a, b) MINI_CMP(a, b, Lt, "<", )
#define EXPECT_GE(a, b) MINI_CMP(a, b, Ge, ">=", )
#define EXPECT_GT(a, b) MINI_CMP(a, b, Gt, ">", )
#define ASSERT_EQ(a, b) MINI_CMP(a, b, Eq, "==", return)
#define ASSERT_NE(a, b) MINI_CMP(a, b, Ne, "!=", return)
#define ASSERT_LE(a, b) MINI_CMP(a, b, Le, "<=", return)
#define ASSERT_GE(a, b) MINI_CMP(a, b, Ge, ">=", return)
#define ASSERT_GT(a, b) MINI_CMP(a, b, Gt, ">", return)
#define ADD_FAILURE() ::mini_gtest::Failure{__FILE__, __LINE__, "Failed"} = ::mini_gtest::Message()
#define MINI_GTEST_CAT2(a, b) a##b
#define MINI_GTEST_CAT(a, b) MINI_GTEST_CAT2(a, b)
#define SCOPED_TRACE(msg) ::mini_gtest::Trace MINI_GTEST_CAT(mini_trace_, __LINE__)(msg)
