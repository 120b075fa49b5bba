#include "orthosim/core/parse_number.hpp"

#include <charconv>
#include <cmath>
#include <limits>
#include <system_error>

namespace orthosim {
namespace {
// from_chars takes no leading '+'; one is allowed, but not followed by a second sign.
bool strip_plus_sign(std::string_view& text) {
  if (!text.empty() && text.front() == '+') {
    text.remove_prefix(1);
    if (!text.empty() && (text.front() == '+' || text.front() == '-')) return false;
  }
  return !text.empty();
}
}  // namespace

std::optional<double> parse_double(std::string_view text, NonFinite non_finite) {
  if (!strip_plus_sign(text)) return std::nullopt;
  double value = 0;
  const char* last = text.data() + text.size();
  const auto [end, ec] = std::from_chars(text.data(), last, value, std::chars_format::general);
  if (end != last) return std::nullopt;
  if (ec == std::errc::result_out_of_range) {
    // from_chars leaves `value` unset out of range: a negative exponent underflowed (≈ ±0), any
    // other overflowed.
    const bool negative = text.front() == '-';
    const std::size_t e = text.find_first_of("eE");
    if (e != std::string_view::npos && e + 1 < text.size() && text[e + 1] == '-') return negative ? -0.0 : 0.0;
    if (non_finite != NonFinite::accept) return std::nullopt;
    return negative ? -std::numeric_limits<double>::infinity() : std::numeric_limits<double>::infinity();
  }
  if (ec != std::errc()) return std::nullopt;
  if (non_finite == NonFinite::refuse && !std::isfinite(value)) return std::nullopt;
  return value;
}

std::optional<long long> parse_integer(std::string_view text) {
  if (!strip_plus_sign(text)) return std::nullopt;
  long long value = 0;
  const char* last = text.data() + text.size();
  const auto [end, ec] = std::from_chars(text.data(), last, value);
  if (ec != std::errc() || end != last) return std::nullopt;
  return value;
}

std::string_view skip_leading_space(std::string_view text) {
  const std::size_t start = text.find_first_not_of(" \t\n\v\f\r");
  return start == std::string_view::npos ? std::string_view() : text.substr(start);
}

}  // namespace orthosim
