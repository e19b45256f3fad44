#include "core/config.h"

#include <toml++/toml.h>

#include <functional>
#include <limits>
#include <set>
#include <sstream>

#include "core/file_util.h"

namespace m23 {

struct ConfigDocument::Impl {
  toml::table root;
  std::set<const toml::node*> read;
  std::vector<std::string> errors;
};

namespace {

const char* TypeName(const toml::node& node) {
  switch (node.type()) {
    case toml::node_type::table: return "a table";
    case toml::node_type::array: return "an array";
    case toml::node_type::string: return "a string";
    case toml::node_type::integer: return "an integer";
    case toml::node_type::floating_point: return "a number";
    case toml::node_type::boolean: return "a boolean";
    case toml::node_type::date: return "a date";
    case toml::node_type::time: return "a time";
    case toml::node_type::date_time: return "a date-time";
    default: return "nothing";
  }
}

}  // namespace

StatusOr<std::unique_ptr<ConfigDocument>> ConfigDocument::FromString(const std::string& text,
                                                                     const std::string& source) {
  std::unique_ptr<ConfigDocument> doc(new ConfigDocument);
  doc->impl_ = std::make_unique<Impl>();
  doc->source_ = source;
  try {
    doc->impl_->root = toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    std::ostringstream message;
    message << source << ":" << e.source().begin.line << ":" << e.source().begin.column
            << ": not valid TOML: " << e.description();
    return InvalidInput(message.str());
  }
  return doc;
}

StatusOr<std::unique_ptr<ConfigDocument>> ConfigDocument::FromFile(const std::filesystem::path& path) {
  M23_ASSIGN_OR_RETURN(std::string text, ReadTextFile(path));
  return FromString(text, path.string());
}

ConfigDocument::~ConfigDocument() = default;

ConfigSection ConfigDocument::Root() {
  return ConfigSection(this, &impl_->root, "");
}

void ConfigDocument::RecordError(const std::string& message) {
  impl_->errors.push_back(message);
}

void ConfigDocument::MarkRead(const void* node) {
  impl_->read.insert(static_cast<const toml::node*>(node));
}

std::string ConfigDocument::Location(const void* node) const {
  const auto& region = static_cast<const toml::node*>(node)->source();
  std::ostringstream out;
  out << source_;
  if (region.begin.line > 0) out << ":" << region.begin.line << ":" << region.begin.column;
  return out.str();
}

Status ConfigDocument::Finish() {
  if (!impl_->errors.empty()) {
    std::string message = impl_->errors.front();
    if (impl_->errors.size() > 1) {
      message += " (and " + std::to_string(impl_->errors.size() - 1) + " more errors)";
    }
    return InvalidInput(message);
  }
  // Walk the document for keys nobody read: a typo in a config must not pass silently.
  std::string unknown;
  std::function<void(const toml::table&, const std::string&)> walk = [&](const toml::table& table,
                                                                         const std::string& prefix) {
    for (const auto& [key, node] : table) {
      if (!unknown.empty()) return;
      const std::string name = prefix.empty() ? std::string(key.str()) : prefix + "." + std::string(key.str());
      if (!impl_->read.count(&node)) {
        unknown = Location(&node) + ": unknown field '" + name + "'";
      } else if (node.is_table()) {
        walk(*node.as_table(), name);
      } else if (const toml::array* array = node.as_array(); array && array->is_array_of_tables()) {
        for (size_t i = 0; i < array->size(); ++i)
          walk(*array->get(i)->as_table(), name + "[" + std::to_string(i) + "]");
      }
    }
  };
  walk(impl_->root, "");
  if (!unknown.empty()) return InvalidInput(unknown);
  return Status::Ok();
}

std::string ConfigSection::FieldName(const std::string& key) const {
  return path_.empty() ? key : path_ + "." + key;
}

const void* ConfigSection::Lookup(const std::string& key) {
  if (!table_) return nullptr;
  const toml::node* node = static_cast<const toml::table*>(table_)->get(key);
  if (node) doc_->MarkRead(node);
  return node;
}

bool ConfigSection::Has(const std::string& key) {
  return Lookup(key) != nullptr;
}

void ConfigSection::Fail(const std::string& key, const std::string& what) {
  const void* node = table_ ? static_cast<const toml::table*>(table_)->get(key) : nullptr;
  const std::string where = node ? doc_->Location(node) : doc_->source();
  doc_->RecordError(where + ": field '" + FieldName(key) + "': " + what);
}

namespace {

template <typename T>
std::string Describe(const toml::node& node) {
  std::ostringstream out;
  out << TypeName(node);
  if (node.is_value()) {
    out << " (";
    node.visit([&](const auto& v) {
      if constexpr (toml::is_value<decltype(v)>) out << v;
    });
    out << ")";
  }
  return out.str();
}

}  // namespace

void ConfigSection::Read(const std::string& key, bool* out) {
  const auto* node = static_cast<const toml::node*>(Lookup(key));
  if (!node) return;
  if (auto v = node->value_exact<bool>()) {
    *out = *v;
  } else {
    Fail(key, "expected a boolean (true or false), got " + Describe<bool>(*node));
  }
}

void ConfigSection::Read(const std::string& key, int* out) {
  const auto* node = static_cast<const toml::node*>(Lookup(key));
  if (!node) return;
  if (auto v = node->value_exact<int64_t>()) {
    if (*v < std::numeric_limits<int>::min() || *v > std::numeric_limits<int>::max()) {
      Fail(key, "integer out of range: " + std::to_string(*v));
    } else {
      *out = static_cast<int>(*v);
    }
  } else {
    Fail(key, "expected an integer, got " + Describe<int>(*node));
  }
}

void ConfigSection::Read(const std::string& key, double* out) {
  const auto* node = static_cast<const toml::node*>(Lookup(key));
  if (!node) return;
  if (auto v = node->value_exact<double>()) {
    *out = *v;
  } else if (auto i = node->value_exact<int64_t>()) {
    *out = static_cast<double>(*i);
  } else {
    Fail(key, "expected a number, got " + Describe<double>(*node));
  }
}

void ConfigSection::Read(const std::string& key, std::string* out) {
  const auto* node = static_cast<const toml::node*>(Lookup(key));
  if (!node) return;
  if (auto v = node->value_exact<std::string>()) {
    *out = *v;
  } else {
    Fail(key, "expected a string, got " + Describe<std::string>(*node));
  }
}

void ConfigSection::Read(const std::string& key, std::vector<double>* out) {
  const auto* node = static_cast<const toml::node*>(Lookup(key));
  if (!node) return;
  const toml::array* array = node->as_array();
  if (!array) return Fail(key, "expected an array of numbers, got " + Describe<double>(*node));
  std::vector<double> values;
  for (size_t i = 0; i < array->size(); ++i) {
    const toml::node& item = *array->get(i);
    if (auto d = item.value_exact<double>()) {
      values.push_back(*d);
    } else if (auto n = item.value_exact<int64_t>()) {
      values.push_back(static_cast<double>(*n));
    } else {
      return Fail(key, "element " + std::to_string(i) + ": expected a number, got " + Describe<double>(item));
    }
  }
  *out = std::move(values);
}

void ConfigSection::Read(const std::string& key, std::vector<std::string>* out) {
  const auto* node = static_cast<const toml::node*>(Lookup(key));
  if (!node) return;
  const toml::array* array = node->as_array();
  if (!array) return Fail(key, "expected an array of strings, got " + Describe<std::string>(*node));
  std::vector<std::string> values;
  for (size_t i = 0; i < array->size(); ++i) {
    auto s = array->get(i)->value_exact<std::string>();
    if (!s) return Fail(key, "element " + std::to_string(i) + ": expected a string");
    values.push_back(*s);
  }
  *out = std::move(values);
}

void ConfigSection::Read(const std::string& key, std::vector<int>* out) {
  const auto* node = static_cast<const toml::node*>(Lookup(key));
  if (!node) return;
  const toml::array* array = node->as_array();
  if (!array) return Fail(key, "expected an array of integers, got " + Describe<int>(*node));
  std::vector<int> values;
  for (size_t i = 0; i < array->size(); ++i) {
    auto v = array->get(i)->value_exact<int64_t>();
    if (!v || *v < std::numeric_limits<int>::min() || *v > std::numeric_limits<int>::max()) {
      return Fail(key, "element " + std::to_string(i) + ": expected an integer, got " + Describe<int>(*array->get(i)));
    }
    values.push_back(static_cast<int>(*v));
  }
  *out = std::move(values);
}

ConfigSection ConfigSection::Section(const std::string& key) {
  const auto* node = static_cast<const toml::node*>(Lookup(key));
  if (!node) return ConfigSection(doc_, nullptr, FieldName(key));
  if (!node->is_table()) {
    Fail(key, std::string("expected a table, got ") + TypeName(*node));
    return ConfigSection(doc_, nullptr, FieldName(key));
  }
  return ConfigSection(doc_, node->as_table(), FieldName(key));
}

std::vector<ConfigSection> ConfigSection::Sections(const std::string& key) {
  std::vector<ConfigSection> out;
  const auto* node = static_cast<const toml::node*>(Lookup(key));
  if (!node) return out;
  const toml::array* array = node->as_array();
  if (!array || !array->is_array_of_tables()) {
    Fail(key, std::string("expected an array of tables ([[") + FieldName(key) + "]]), got " + TypeName(*node));
    return out;
  }
  for (size_t i = 0; i < array->size(); ++i) {
    const toml::node* element = array->get(i);
    doc_->MarkRead(element);
    out.push_back(ConfigSection(doc_, element->as_table(), FieldName(key) + "[" + std::to_string(i) + "]"));
  }
  return out;
}

std::vector<std::string> ConfigSection::Keys() const {
  std::vector<std::string> out;
  if (!table_) return out;
  for (const auto& [key, node] : *static_cast<const toml::table*>(table_)) out.emplace_back(key.str());
  return out;
}

}  // namespace m23
