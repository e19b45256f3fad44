// CLI flags from an option table (core/options.h): each field whose table entry names a flag gets
// it, with the table's help, bounds and the TOML key it shares, so a flag and its config key can
// never drift apart.
#pragma once

#include <CLI/CLI.hpp>
#include <string>
#include <type_traits>

#include "core/options.h"

namespace m23::apps {

/// Adds the flags `Options::Fields` names to `cmd`, bound to `options`' fields; their help names
/// the key in the config's `[table]` (none when `table` is empty: flags only).
template <typename Options>
void AddOptionFlags(CLI::App* cmd, Options* options, const std::string& table) {
  Options::Fields(*options, [cmd, &table](const char* key, auto& value, const Opt& spec) {
    using T = std::decay_t<decltype(value)>;
    if (spec.flag().empty() || spec.runtime()) return;
    std::string help = (spec.flag()[0] == '!' ? "turn off: " : "") + spec.help();
    const std::string expected = spec.Expected();
    if (!table.empty())
      help += " (config: [" + table + "] " + key + (expected.empty() ? "" : "; " + expected) + ")";
    else if (!expected.empty())
      help += " (" + expected + ")";
    if constexpr (std::is_same_v<T, bool>) {
      cmd->add_flag(spec.flag(), value, help);
    } else if constexpr (kIsOptionValue<T>) {
      cmd->add_option(spec.flag(), value, help)->capture_default_str();
    }
  });
}

}  // namespace m23::apps
