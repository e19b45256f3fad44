// Option structs that name each field once: its key (the TOML key, and the JSON key of stamps and
// reports), its bounds, its CLI flag when it has one, and its help. As COLMAP's option manager
// registers a field once for both its CLI and its INI file, everything else comes from that table:
//
//   struct FooOptions {
//     double sigma_deg = 4;      ///< ...
//     std::string method = "a";  ///< ...
//     int threads = 0;           ///< ...
//     template <typename Self, typename Visit>
//     static void Fields(Self& self, Visit&& visit) {
//       visit("sigma_deg", self.sigma_deg, Opt().Above(0).Below(90).Flag("--sigma").Help("blur, degrees"));
//       visit("method", self.method, Opt().OneOf({"a", "b"}).Help("how"));
//       visit("threads", self.threads, Opt().AtLeast(0).Untracked().Help("worker threads, 0: all"));
//     }
//   };
//
//  - ReadOptionFields (core/config.h): reads the fields from a TOML table (config files).
//  - CheckOptionFields: every number finite and within its bounds, every string one of its
//    choices; InvalidInput "key: must be in (0, 90), got 95" otherwise. A struct's Check() calls
//    it and then checks what involves several fields.
//  - OptionFieldsToJson: the fields as JSON; with `kTrackedOnly`, without the Untracked ones (they
//    change how fast, not what is computed), which is what a step's stamp hashes. A knob added to
//    the table is hashed, so a step whose knob changed runs again (tests/pipeline prove it).
//  - DescribeOptionFields: key, default, bounds and help of each field, for `--help-config`.
//  - AddOptionFlags (apps/option_flags.h): the CLI flags the table names, with their help.
// Fields set by the caller at run time rather than by a user (a view's intrinsics) are listed
// with Opt().Runtime(): none of the above reads, checks or hashes them, and the table still
// accounts for every member (TableSize against kMemberCount, for the tests that prove no member
// is left out).
#pragma once

#include <cmath>
#include <initializer_list>
#include <limits>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "core/json.h"
#include "core/status.h"

namespace m23 {

/// What the table says of one field: bounds, choices, flag, help. Built fluently:
/// `Opt().AtLeast(0).AtMost(1).Help("...")`.
class Opt {
 public:
  Opt& AtLeast(double v) {
    min_ = v, min_open_ = false, has_min_ = true;
    return *this;
  }
  Opt& Above(double v) {
    min_ = v, min_open_ = true, has_min_ = true;
    return *this;
  }
  Opt& AtMost(double v) {
    max_ = v, max_open_ = false, has_max_ = true;
    return *this;
  }
  Opt& Below(double v) {
    max_ = v, max_open_ = true, has_max_ = true;
    return *this;
  }
  /// [lo, hi].
  Opt& In(double lo, double hi) { return AtLeast(lo).AtMost(hi); }
  Opt& OneOf(std::initializer_list<const char*> choices) {
    choices_.assign(choices.begin(), choices.end());
    return *this;
  }
  /// The CLI flag, in CLI11's syntax ("--blur-edges", or "!--no-snap" for a bool it clears).
  Opt& Flag(const char* flag) {
    flag_ = flag;
    return *this;
  }
  Opt& Help(const char* help) {
    help_ = help;
    return *this;
  }
  /// Changes how fast the result is computed, not the result: left out of step stamps.
  Opt& Untracked() {
    tracked_ = false;
    return *this;
  }
  /// Set by the caller at run time, not by a user: not read, checked, hashed or described.
  Opt& Runtime() {
    runtime_ = true, tracked_ = false;
    return *this;
  }

  const std::string& flag() const { return flag_; }
  const std::string& help() const { return help_; }
  const std::vector<std::string>& choices() const { return choices_; }
  bool tracked() const { return tracked_; }
  bool runtime() const { return runtime_; }
  bool has_min() const { return has_min_; }
  bool has_max() const { return has_max_; }
  double min() const { return min_; }
  double max() const { return max_; }
  bool min_open() const { return min_open_; }
  bool max_open() const { return max_open_; }

  /// What a value must be, e.g. "in (0, 90]", "> 0", "<= 16", "'l2' or 'robust'"; "" when free.
  std::string Expected() const;
  /// Whether `v` is within the bounds (and finite).
  bool Admits(double v) const;
  /// Whether `v` is one of the choices (or there are none).
  bool Admits(const std::string& v) const;

 private:
  double min_ = 0, max_ = 0;
  bool has_min_ = false, has_max_ = false, min_open_ = false, max_open_ = false;
  std::vector<std::string> choices_;
  std::string flag_, help_;
  bool tracked_ = true, runtime_ = false;
};

/// The types a table's user-set fields may have (what ConfigSection::Read and Json take). Runtime
/// fields may be of any type.
template <typename T>
inline constexpr bool kIsOptionValue =
    std::is_same_v<T, bool> || std::is_same_v<T, int> || std::is_same_v<T, double> || std::is_same_v<T, std::string> ||
    std::is_same_v<T, std::vector<double>> || std::is_same_v<T, std::vector<int>> ||
    std::is_same_v<T, std::vector<std::string>>;

/// InvalidInput "key: must be <expected>, got <value>" for a value outside its field's spec.
Status OptionOutOfRange(const char* key, const Opt& spec, const std::string& got);

/// Checks every field of `options` against its spec (see the top of this file). The first field
/// out of bounds is named.
template <typename Options>
Status CheckOptionFields(const Options& options) {
  Status status;
  Options::Fields(options, [&status](const char* key, const auto& value, const Opt& spec) {
    using T = std::decay_t<decltype(value)>;
    if (!status.ok() || spec.runtime()) return;
    if constexpr (std::is_same_v<T, bool>) {
      return;
    } else if constexpr (std::is_arithmetic_v<T>) {
      if (!spec.Admits(static_cast<double>(value))) status = OptionOutOfRange(key, spec, Json(value).dump());
    } else if constexpr (std::is_same_v<T, std::string>) {
      if (!spec.Admits(value)) status = OptionOutOfRange(key, spec, "'" + value + "'");
    }
  });
  return status;
}

/// Which fields OptionFieldsToJson writes.
enum class OptionFieldsJson {
  kAll,          ///< Every field a user sets (reports).
  kTrackedOnly,  ///< Without the Untracked ones: what a step's stamp hashes.
};

/// The fields as a JSON object keyed by the table's keys (Runtime fields left out).
template <typename Options>
Json OptionFieldsToJson(const Options& options, OptionFieldsJson which = OptionFieldsJson::kAll) {
  Json json = Json::object();
  Options::Fields(options, [&json, which](const char* key, const auto& value, const Opt& spec) {
    using T = std::decay_t<decltype(value)>;
    if constexpr (kIsOptionValue<T>) {
      if (spec.runtime() || (which == OptionFieldsJson::kTrackedOnly && !spec.tracked())) return;
      json[key] = value;
    }
  });
  return json;
}

/// One field as the table describes it.
struct OptionFieldInfo {
  std::string key;
  Json value;  ///< The value in the struct it was described from (its default, for a fresh one).
  Opt spec;
};

/// Every field a user sets, in table order.
template <typename Options>
std::vector<OptionFieldInfo> DescribeOptionFields(const Options& options) {
  std::vector<OptionFieldInfo> out;
  Options::Fields(options, [&out](const char* key, const auto& value, const Opt& spec) {
    using T = std::decay_t<decltype(value)>;
    if constexpr (kIsOptionValue<T>) {
      if (!spec.runtime()) out.push_back({key, Json(value), spec});
    }
  });
  return out;
}

/// Entries of `Options::Fields` (Runtime ones included).
template <typename Options>
size_t TableSize(const Options& options) {
  size_t n = 0;
  Options::Fields(options, [&n](const char*, const auto&, const Opt&) { ++n; });
  return n;
}

namespace internal {
// Converts to a reference to any type, so that `T{AnyMember{}, ...}` is well-formed exactly when
// the aggregate T has at least that many members (the technique of Boost.PFR).
struct AnyMember {
  template <typename T>
  operator T&() const;  // never defined: used in unevaluated contexts only
};
template <typename T, size_t... I>
constexpr bool BraceInitializableWith(std::index_sequence<I...>) {
  return requires {
    T{(void(I), AnyMember{})...};
  };
}
template <typename T, size_t N = 0>
constexpr size_t CountMembers() {
  if constexpr (BraceInitializableWith<T>(std::make_index_sequence<N + 1>{})) {
    return CountMembers<T, N + 1>();
  } else {
    return N;
  }
}
}  // namespace internal

/// Members of the aggregate T (an option struct: public members with defaults, no constructor).
/// Tests compare it with TableSize to prove that no member is left out of the table.
template <typename T>
inline constexpr size_t kMemberCount = internal::CountMembers<T>();

}  // namespace m23
