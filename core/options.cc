#include "core/options.h"

#include <fmt/format.h>

namespace m23 {

std::string Opt::Expected() const {
  if (!choices_.empty()) {
    std::string out;
    for (size_t i = 0; i < choices_.size(); ++i) {
      if (i > 0) out += i + 1 == choices_.size() ? " or " : ", ";
      out += "'" + choices_[i] + "'";
    }
    return choices_.size() > 2 ? "one of " + out : out;
  }
  if (has_min_ && has_max_) {
    return fmt::format("in {}{:g}, {:g}{}", min_open_ ? "(" : "[", min_, max_, max_open_ ? ")" : "]");
  }
  if (has_min_) return fmt::format("{} {:g}", min_open_ ? ">" : ">=", min_);
  if (has_max_) return fmt::format("{} {:g}", max_open_ ? "<" : "<=", max_);
  return "";
}

bool Opt::Admits(double v) const {
  if (!std::isfinite(v)) return false;
  if (has_min_ && (min_open_ ? !(v > min_) : !(v >= min_))) return false;
  if (has_max_ && (max_open_ ? !(v < max_) : !(v <= max_))) return false;
  return true;
}

bool Opt::Admits(const std::string& v) const {
  if (choices_.empty()) return true;
  for (const std::string& c : choices_) {
    if (c == v) return true;
  }
  return false;
}

Status OptionOutOfRange(const char* key, const Opt& spec, const std::string& got) {
  const std::string expected = spec.Expected();
  return InvalidInput(std::string(key) + ": must be " + (expected.empty() ? "finite" : expected) + ", got " + got);
}

}  // namespace m23
