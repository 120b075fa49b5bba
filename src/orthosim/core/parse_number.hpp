#pragma once
// Numbers read from files and the command line, the same on every machine: '.' is the decimal
// point whatever the C locale says (std::stod and strtod follow setlocale, so "1.5" read as 1 under
// a German locale). Built on std::from_chars, which never consults the locale.
#include <optional>
#include <string_view>

namespace orthosim {

/// Whether "inf", "nan" and numbers beyond double are read or refused. The readers that reject
/// non-finite values themselves, with a message about the value rather than its syntax, read them.
enum class NonFinite {
  refuse,        ///< finite numbers only
  accept_words,  ///< "inf", "infinity", "nan" read as such; "1e400" refused (std::stod's rule)
  accept,        ///< the words, and overflow read as ±inf (strtod's rule)
};

/// A real number spanning all of `text`: optional sign, digits with '.' as decimal point,
/// optional exponent ("-2.5", "+1e3", ".5"). Refused: blanks, ',' as decimal point, hex, a
/// second sign, trailing characters, and (unless `non_finite` is accept) inf, nan and overflow.
/// An underflowing exponent ("1e-400") reads as ±0.
std::optional<double> parse_double(std::string_view text, NonFinite non_finite = NonFinite::refuse);

/// A whole number spanning all of `text` (optional sign), within the range of long long.
std::optional<long long> parse_integer(std::string_view text);

/// `text` without its leading blanks (space, \t, \n, \v, \f, \r) — what std::stod skipped, for the
/// readers that have always tolerated them.
std::string_view skip_leading_space(std::string_view text);

}  // namespace orthosim
