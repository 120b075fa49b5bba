#include "orthosim/core/parse_number.hpp"

#include <gtest/gtest.h>

#include <clocale>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <string>

namespace orthosim {
namespace {

TEST(ParseDouble, ReadsDecimalNumbersThatAreTheWholeText) {
  EXPECT_EQ(parse_double("1.5"), 1.5);
  EXPECT_EQ(parse_double("-2.25"), -2.25);
  EXPECT_EQ(parse_double("+3"), 3.0);
  EXPECT_EQ(parse_double(".5"), 0.5);
  EXPECT_EQ(parse_double("1."), 1.0);
  EXPECT_EQ(parse_double("-1e3"), -1000.0);
  EXPECT_EQ(parse_double("2.5E-2"), 0.025);
  EXPECT_EQ(parse_double("0.1"), 0.1);  // correctly rounded, as the compiler reads the literal
  EXPECT_EQ(parse_double("1.7976931348623157e308"), std::numeric_limits<double>::max());
}

TEST(ParseDouble, RefusesACommaAsDecimalPointAndAnythingNotAWholeNumber) {
  for (const char* text : {"1,5", "", " ", "1.5 ", " 1.5", "1.5x", "x1.5", "1..5", "+-1", "-+1", "++1", "+", "-",
                           "e3", "1e", "0x10", "1 000", "--1"}) {
    SCOPED_TRACE(std::string("'") + text + "'");
    EXPECT_FALSE(parse_double(text).has_value());
    EXPECT_FALSE(parse_double(text, NonFinite::accept).has_value());
  }
}

TEST(ParseDouble, NonFiniteValuesOnlyWhenAsked) {
  for (const char* text : {"inf", "-inf", "infinity", "nan", "NaN", "1e400", "-1e400"}) {
    SCOPED_TRACE(text);
    EXPECT_FALSE(parse_double(text).has_value());
  }
  // std::stod's rule: the words are read, a number beyond double is not.
  EXPECT_EQ(parse_double("-inf", NonFinite::accept_words), -std::numeric_limits<double>::infinity());
  EXPECT_TRUE(std::isnan(*parse_double("nan", NonFinite::accept_words)));
  EXPECT_FALSE(parse_double("1e400", NonFinite::accept_words).has_value());
  // strtod's rule: overflow reads as an infinity of the right sign.
  EXPECT_EQ(parse_double("1e400", NonFinite::accept), std::numeric_limits<double>::infinity());
  EXPECT_EQ(parse_double("-1e400", NonFinite::accept), -std::numeric_limits<double>::infinity());
}

TEST(ParseDouble, UnderflowReadsAsSignedZero) {
  const auto positive = parse_double("1e-400"), negative = parse_double("-1e-400");
  ASSERT_TRUE(positive && negative);
  EXPECT_EQ(*positive, 0.0);
  EXPECT_FALSE(std::signbit(*positive));
  EXPECT_EQ(*negative, 0.0);
  EXPECT_TRUE(std::signbit(*negative));
}

TEST(ParseInteger, ReadsWholeNumbersInRangeOnly) {
  EXPECT_EQ(parse_integer("42"), 42);
  EXPECT_EQ(parse_integer("+7"), 7);
  EXPECT_EQ(parse_integer("-3"), -3);
  EXPECT_EQ(parse_integer("9223372036854775807"), std::numeric_limits<long long>::max());
  for (const char* text : {"", "+", "1.0", "1e3", " 1", "1 ", "+-1", "9223372036854775808", "0x10", "1,000"}) {
    SCOPED_TRACE(std::string("'") + text + "'");
    EXPECT_FALSE(parse_integer(text).has_value());
  }
}

TEST(SkipLeadingSpace, DropsTheBlanksStodSkipped) {
  EXPECT_EQ(skip_leading_space(" \t\r\n\v\f1.5 "), "1.5 ");
  EXPECT_EQ(skip_leading_space("1.5"), "1.5");
  EXPECT_EQ(skip_leading_space("  "), "");
}

// A locale whose decimal point is ',' makes std::strtod read "1.5" as 1; the reader must not care.
TEST(ParseDouble, IgnoresTheCLocale) {
  const std::string before = std::setlocale(LC_NUMERIC, nullptr);
  const char* comma_locale = nullptr;
  for (const char* name : {"de_DE.UTF-8", "de_DE.utf8", "de_DE", "fr_FR.UTF-8", "fr_FR.utf8", "fr_FR"}) {
    if (std::setlocale(LC_NUMERIC, name) != nullptr) {
      comma_locale = name;
      break;
    }
  }
  if (comma_locale == nullptr) {
    GTEST_SKIP() << "no locale with ',' as decimal point is installed (e.g. localedef -i de_DE -f UTF-8 "
                    "DIR/de_DE.UTF-8 and LOCPATH=DIR)";
  }
  // The precondition that makes this test mean something: the C library now reads "1.5" as 1.
  const double c_library = std::strtod("1.5", nullptr);
  const auto ours = parse_double("1.5"), comma = parse_double("1,5");
  const auto integer = parse_integer("1500");
  std::setlocale(LC_NUMERIC, before.c_str());
  EXPECT_EQ(c_library, 1.0) << comma_locale;
  EXPECT_EQ(ours, 1.5);
  EXPECT_FALSE(comma.has_value());
  EXPECT_EQ(integer, 1500);
}

}  // namespace
}  // namespace orthosim
