// Expected<T> and Expected<void>: the core's one error style (expected.h).
#include <gtest/gtest.h>

#include <stdexcept>
#include <string>
#include <type_traits>

#include "propeml/common/expected.h"

namespace {

using propeml::Expected;

Expected<void> writeSomething(bool succeed) {
  if (!succeed) return Expected<void>::failure("out.csv: cannot write");
  return Expected<void>::success();
}

Expected<int> parsePositive(int v) {
  if (v <= 0) return Expected<int>::failure("value " + std::to_string(v) + ": must be > 0");
  return v;
}

/// Propagates an Expected<int>'s error through an Expected<void>.
Expected<void> checkPositive(int v) {
  const Expected<int> p = parsePositive(v);
  if (!p) return Expected<void>::failure("check: " + p.error());
  return {};
}

TEST(ExpectedVoid, DefaultConstructedIsSuccess) {
  const Expected<void> st;
  EXPECT_TRUE(st.ok());
  EXPECT_TRUE(static_cast<bool>(st));
  EXPECT_EQ(st.error(), "");
  EXPECT_NO_THROW(st.value());
}

TEST(ExpectedVoid, SuccessIsOk) {
  const Expected<void> st = writeSomething(true);
  EXPECT_TRUE(st.ok());
  EXPECT_EQ(st.error(), "");
}

TEST(ExpectedVoid, FailureCarriesTheMessage) {
  const Expected<void> st = writeSomething(false);
  EXPECT_FALSE(st.ok());
  EXPECT_FALSE(static_cast<bool>(st));
  EXPECT_EQ(st.error(), "out.csv: cannot write");
}

TEST(ExpectedVoid, ValueOnAFailureThrowsLogicErrorWithTheMessage) {
  const Expected<void> st = writeSomething(false);
  try {
    st.value();
    FAIL() << "value() did not throw";
  } catch (const std::logic_error& e) {
    EXPECT_NE(std::string(e.what()).find("out.csv: cannot write"), std::string::npos) << e.what();
  }
}

TEST(ExpectedVoid, AnEmptyFailureMessageStillReadsAsAnError) {
  // error().empty() is the success test some callers use: a failure must
  // never look like one.
  const Expected<void> st = Expected<void>::failure("");
  EXPECT_FALSE(st.ok());
  EXPECT_FALSE(st.error().empty());
  const Expected<int> v = Expected<int>::failure("");
  EXPECT_FALSE(v.ok());
  EXPECT_FALSE(v.error().empty());
}

TEST(ExpectedVoid, PropagatesAnotherExpectedsError) {
  EXPECT_TRUE(checkPositive(3).ok());
  const Expected<void> st = checkPositive(-2);
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.error(), "check: value -2: must be > 0");
}

TEST(ExpectedVoid, CopiesKeepTheState) {
  Expected<void> a = writeSomething(false);
  const Expected<void> b = a;
  a = Expected<void>::success();
  EXPECT_TRUE(a.ok());
  EXPECT_FALSE(b.ok());
  EXPECT_EQ(b.error(), "out.csv: cannot write");
}

TEST(ExpectedVoid, IsNotImplicitlyABool) {
  // explicit operator bool: `bool b = f();` and `int n = f();` do not compile,
  // so a caller cannot mistake it for the old "true on success" bools.
  static_assert(!std::is_convertible<Expected<void>, bool>::value, "must not convert implicitly");
  static_assert(std::is_constructible<bool, Expected<void>>::value, "explicit bool for if (st)");
  static_assert(!std::is_convertible<Expected<int>, bool>::value, "must not convert implicitly");
  static_assert(!std::is_convertible<std::string, Expected<void>>::value,
                "a string is not a status: failure() says which it is");
}

TEST(ExpectedT, ValueAndError) {
  const Expected<int> ok = parsePositive(4);
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok.value(), 4);
  EXPECT_EQ(*ok, 4);
  EXPECT_EQ(ok.error(), "");
  const Expected<int> bad = parsePositive(0);
  EXPECT_FALSE(bad.ok());
  EXPECT_EQ(bad.error(), "value 0: must be > 0");
  EXPECT_THROW(static_cast<void>(bad.value()), std::logic_error);
}

TEST(ParamError, IsAnInvalidArgumentNamingKeyAndValue) {
  const propeml::ParamError e = propeml::paramError("map.resolution_m", 0.05, "must be in [0.2, 1.5]");
  EXPECT_STREQ(e.what(), "map.resolution_m = 0.05: must be in [0.2, 1.5]");
  const std::invalid_argument& base = e;
  EXPECT_STREQ(base.what(), e.what());
}

}  // namespace
