// Configuration files as JSON values: `.yaml` / `.yml` are parsed as YAML
// (a mapping of the same keys), anything else as JSON. Errors name the file.
#pragma once
#include <nlohmann/json.hpp>
#include <string>

namespace tulip {

// The file's content as a JSON value. DataError naming `path` when it cannot
// be read or parsed.
nlohmann::json read_config_file(const std::string& path);

// YAML text as a JSON value: plain scalars become null / bool / integer /
// number where they read as one (YAML 1.2 core schema), quoted ones stay
// strings; `source` names the text in errors.
nlohmann::json yaml_to_json(const std::string& text, const std::string& source);

}  // namespace tulip
