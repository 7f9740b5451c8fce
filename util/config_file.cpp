#include "util/config_file.h"

#include <cerrno>

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "util/atomic_file.h"
#include "util/error.h"

namespace tulip {
namespace {

// The YAML core schema's number forms, matched by hand: std::regex recurses
// once per character and overflows the stack on a long scalar.
size_t skip_digits(const std::string& s, size_t i) {
  while (i < s.size() && s[i] >= '0' && s[i] <= '9') ++i;
  return i;
}

size_t skip_sign(const std::string& s, size_t i) { return i < s.size() && (s[i] == '-' || s[i] == '+') ? i + 1 : i; }

// [-+]?[0-9]+
bool is_integer(const std::string& s) {
  const size_t i = skip_sign(s, 0), j = skip_digits(s, i);
  return j > i && j == s.size();
}

// [-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?
bool is_float(const std::string& s) {
  const size_t i = skip_sign(s, 0);
  size_t k = skip_digits(s, i);
  bool digits = k > i;
  if (k < s.size() && s[k] == '.') {
    const size_t f = skip_digits(s, k + 1);
    digits = digits || f > k + 1;
    k = f;
  }
  if (!digits) return false;
  if (k < s.size() && (s[k] == 'e' || s[k] == 'E')) {
    const size_t e = skip_sign(s, k + 1);
    k = skip_digits(s, e);
    if (k == e) return false;
  }
  return k == s.size();
}

// Beyond 64 bits an integer is a double all the same, as JSON reads it;
// beyond a double's range it is an error, as in JSON.
double finite_number(const std::string& s, const std::string& source) {
  const double v = std::strtod(s.c_str(), nullptr);
  if (!std::isfinite(v)) throw file_error(source, "YAML number out of range: " + s.substr(0, 40) + (s.size() > 40 ? "..." : ""));
  return v;
}

nlohmann::json scalar(const YAML::Node& n, const std::string& source) {
  const std::string& s = n.Scalar();
  if (n.Tag() == "!") return s;  // quoted: always a string
  if (s.empty() || s == "~" || s == "null" || s == "Null" || s == "NULL") return nullptr;
  if (s == "true" || s == "True" || s == "TRUE") return true;
  if (s == "false" || s == "False" || s == "FALSE") return false;
  if (is_integer(s)) {
    errno = 0;
    const long long v = std::strtoll(s.c_str(), nullptr, 10);
    if (errno != ERANGE) return v;
    return finite_number(s, source);
  }
  if (is_float(s)) return finite_number(s, source);
  return s;
}

nlohmann::json convert(const YAML::Node& n, const std::string& source) {
  switch (n.Type()) {
    case YAML::NodeType::Null:
    case YAML::NodeType::Undefined:
      return nullptr;
    case YAML::NodeType::Scalar:
      return scalar(n, source);
    case YAML::NodeType::Sequence: {
      nlohmann::json a = nlohmann::json::array();
      for (const auto& x : n) a.push_back(convert(x, source));
      return a;
    }
    case YAML::NodeType::Map: {
      nlohmann::json o = nlohmann::json::object();
      for (const auto& kv : n) {
        if (!kv.first.IsScalar()) throw file_error(source, "YAML mapping keys must be plain strings");
        o[kv.first.Scalar()] = convert(kv.second, source);
      }
      return o;
    }
  }
  return nullptr;
}

}  // namespace

nlohmann::json yaml_to_json(const std::string& text, const std::string& source) {
  try {
    return convert(YAML::Load(text), source);
  } catch (const YAML::Exception& e) {
    const std::string where = e.mark.line >= 0 ? "line " + std::to_string(e.mark.line + 1) + ": " : "";
    throw file_error(source, "not valid YAML: " + where + e.msg);
  }
}

nlohmann::json read_config_file(const std::string& path) {
  const std::string text = read_file(path);
  const std::string ext = std::filesystem::path(path).extension().string();
  if (ext == ".yaml" || ext == ".yml") return yaml_to_json(text, path);
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw file_error(path, std::string("not valid JSON: ") + e.what());
  }
}

}  // namespace tulip
