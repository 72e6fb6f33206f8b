// A small JSON reader: enough for export.json and a safetensors header (objects, arrays, strings
// with escapes, numbers, true, false, null). It reads a whole text into a tree of `Json` values and
// throws std::runtime_error naming the offset where the text stops being JSON.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

namespace dcbf {

struct Json {
    enum class Kind { Null, Bool, Number, String, Array, Object };
    Kind kind = Kind::Null;
    bool boolean = false;
    double number = 0.0;
    std::string text;
    std::vector<Json> items;
    std::map<std::string, Json> fields;

    bool is_object() const { return kind == Kind::Object; }
    bool is_array() const { return kind == Kind::Array; }
    bool is_string() const { return kind == Kind::String; }
    bool is_number() const { return kind == Kind::Number; }
    bool has(const std::string& key) const { return kind == Kind::Object && fields.count(key) > 0; }
    // The member `key` of an object; throws naming the key when it is absent.
    const Json& at(const std::string& key) const;
};

Json parse_json(const std::string& text);

}  // namespace dcbf
