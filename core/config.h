// TOML configuration mapped one-to-one onto option structs.
//
// A ConfigSection reads typed fields of one TOML table into an option struct's members. Every
// error names the file, the line and column, the dotted field path and what was expected; keys
// that no option reads are errors too (a typo must not be silently ignored). Ranges are checked by
// the option struct's own Check(), not here: values are read as given, never clamped.
//
//   M23_ASSIGN_OR_RETURN(auto doc, ConfigDocument::FromFile("rig.toml"));
//   ConfigSection s = doc->Root().Section("simulate");
//   s.Read("views", &options.views);
//   s.Read("noise_deg", &options.noise_deg);
//   M23_RETURN_IF_ERROR(doc->Finish());
//
// Option structs list their fields once (core/options.h); ReadOptionFields reads such a table:
//
//   ReadOptionFields(doc->Root().Section("align"), &alignment_options);
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "core/json.h"
#include "core/options.h"
#include "core/status.h"

namespace m23 {

class ConfigDocument;

/// One table of a document (the root, or `[name]`, possibly absent).
class ConfigSection {
 public:
  /// Whether the table exists in the document.
  bool present() const { return table_ != nullptr; }
  /// Dotted path of this table, "" for the root.
  const std::string& path() const { return path_; }

  /// Reads `key` into `*out` when present (leaves the default otherwise). A value of another
  /// type records an error. Integers are accepted where a double is expected.
  void Read(const std::string& key, bool* out);
  void Read(const std::string& key, int* out);
  void Read(const std::string& key, double* out);
  void Read(const std::string& key, std::string* out);
  void Read(const std::string& key, std::vector<double>* out);
  void Read(const std::string& key, std::vector<std::string>* out);
  void Read(const std::string& key, std::vector<int>* out);

  /// Keys of this table, sorted (TOML tables are unordered); none is marked as read.
  std::vector<std::string> Keys() const;

  /// Whether `key` is present in this table (and marks it as known).
  bool Has(const std::string& key);

  /// A sub-table; absent when missing. A key holding something other than a table is an error.
  ConfigSection Section(const std::string& key);
  /// The tables of an array of tables (`[[key]]`), in order, named "key[i]"; empty when missing.
  /// A key holding something else is an error.
  std::vector<ConfigSection> Sections(const std::string& key);

  /// Records an error about `key` of this table (e.g. from an option struct's Check()).
  void Fail(const std::string& key, const std::string& what);

 private:
  friend class ConfigDocument;
  ConfigSection(ConfigDocument* doc, const void* table, std::string path)
      : doc_(doc), table_(table), path_(std::move(path)) {}
  const void* Lookup(const std::string& key);  // toml::node*, marks the key as read
  std::string FieldName(const std::string& key) const;

  ConfigDocument* doc_;
  const void* table_;  // const toml::table*
  std::string path_;
};

/// A parsed TOML file (or string) and the record of what was read from it.
class ConfigDocument {
 public:
  static StatusOr<std::unique_ptr<ConfigDocument>> FromFile(const std::filesystem::path& path);
  /// `source` names the text in messages (a file name, or e.g. "<test>").
  static StatusOr<std::unique_ptr<ConfigDocument>> FromString(const std::string& text, const std::string& source);
  ~ConfigDocument();

  ConfigSection Root();
  const std::string& source() const { return source_; }

  /// The first recorded error, else an error for the first key that nothing read, else ok.
  Status Finish();

 private:
  friend class ConfigSection;
  ConfigDocument() = default;
  void RecordError(const std::string& message);
  void MarkRead(const void* node);
  std::string Location(const void* node) const;

  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string source_;
};

/// Reads every field `Options::Fields` lists from `section` (absent keys keep their defaults;
/// Runtime fields are not read). Values are not checked here: CheckOptionFields does that.
template <typename Options>
void ReadOptionFields(ConfigSection section, Options* options) {
  Options::Fields(*options, [&section](const char* key, auto& value, const Opt& spec) {
    if constexpr (kIsOptionValue<std::decay_t<decltype(value)>>) {
      if (!spec.runtime()) section.Read(key, &value);
    }
  });
}

}  // namespace m23
