// The JSON reader of json.hpp: recursive descent over the text, one value at a time.
#include "json.hpp"

#include <cstdlib>
#include <stdexcept>

namespace dcbf {

const Json& Json::at(const std::string& key) const {
    auto found = fields.find(key);
    if (kind != Kind::Object || found == fields.end()) throw std::runtime_error("missing key '" + key + "'");
    return found->second;
}

namespace {

struct Reader {
    const std::string& s;
    size_t i = 0;

    [[noreturn]] void fail(const char* what) const {
        throw std::runtime_error(std::string("not valid JSON at byte ") + std::to_string(i) + ": " + what);
    }
    void space() {
        while (i < s.size() && (s[i] == ' ' || s[i] == '\n' || s[i] == '\r' || s[i] == '\t')) ++i;
    }
    bool take(char c) {
        space();
        if (i < s.size() && s[i] == c) { ++i; return true; }
        return false;
    }
    void expect(char c) {
        if (!take(c)) fail("unexpected character");
    }
    void word(const char* w) {
        for (; *w; ++w, ++i)
            if (i >= s.size() || s[i] != *w) fail("unknown word");
    }
    static void utf8(std::string& out, unsigned code) {
        if (code < 0x80) { out += char(code); return; }
        if (code < 0x800) { out += char(0xC0 | (code >> 6)); out += char(0x80 | (code & 0x3F)); return; }
        if (code < 0x10000) {
            out += char(0xE0 | (code >> 12)); out += char(0x80 | ((code >> 6) & 0x3F)); out += char(0x80 | (code & 0x3F));
            return;
        }
        out += char(0xF0 | (code >> 18)); out += char(0x80 | ((code >> 12) & 0x3F));
        out += char(0x80 | ((code >> 6) & 0x3F)); out += char(0x80 | (code & 0x3F));
    }
    unsigned hex4() {
        if (i + 4 > s.size()) fail("short \\u escape");
        unsigned v = unsigned(std::strtoul(s.substr(i, 4).c_str(), nullptr, 16));
        i += 4;
        return v;
    }
    std::string string() {
        expect('"');
        std::string out;
        while (true) {
            if (i >= s.size()) fail("unterminated string");
            char c = s[i++];
            if (c == '"') return out;
            if (c != '\\') { out += c; continue; }
            if (i >= s.size()) fail("unterminated escape");
            char e = s[i++];
            switch (e) {
                case 'n': out += '\n'; break;
                case 't': out += '\t'; break;
                case 'r': out += '\r'; break;
                case 'b': out += '\b'; break;
                case 'f': out += '\f'; break;
                case 'u': {
                    unsigned code = hex4();
                    if (code >= 0xD800 && code < 0xDC00 && i + 1 < s.size() && s[i] == '\\' && s[i + 1] == 'u') {
                        i += 2;
                        code = 0x10000 + ((code - 0xD800) << 10) + (hex4() - 0xDC00);
                    }
                    utf8(out, code);
                    break;
                }
                default: out += e;
            }
        }
    }
    Json value(int depth) {
        if (depth > 64) fail("nested too deep");
        space();
        if (i >= s.size()) fail("unexpected end");
        Json v;
        char c = s[i];
        if (c == '{') return object(depth);
        if (c == '[') return array(depth);
        if (c == '"') { v.kind = Json::Kind::String; v.text = string(); return v; }
        if (c == 't') { word("true"); v.kind = Json::Kind::Bool; v.boolean = true; return v; }
        if (c == 'f') { word("false"); v.kind = Json::Kind::Bool; return v; }
        if (c == 'n') { word("null"); return v; }
        if (c == 'N') { word("NaN"); v.kind = Json::Kind::Number; v.number = 0.0 / 0.0; return v; }  // Python's json writes it
        return number();
    }
    Json number() {
        const char* start = s.c_str() + i;
        char* end = nullptr;
        double x = std::strtod(start, &end);
        if (end == start) fail("expected a value");
        i += size_t(end - start);
        Json v;
        v.kind = Json::Kind::Number;
        v.number = x;
        return v;
    }
    Json object(int depth) {
        expect('{');
        Json v;
        v.kind = Json::Kind::Object;
        if (take('}')) return v;
        do {
            space();
            std::string key = string();
            expect(':');
            v.fields[key] = value(depth + 1);
        } while (take(','));
        expect('}');
        return v;
    }
    Json array(int depth) {
        expect('[');
        Json v;
        v.kind = Json::Kind::Array;
        if (take(']')) return v;
        do v.items.push_back(value(depth + 1));
        while (take(','));
        expect(']');
        return v;
    }
};

}  // namespace

Json parse_json(const std::string& text) {
    Reader reader{text};
    Json v = reader.value(0);
    reader.space();
    if (reader.i != text.size()) reader.fail("text after the value");
    return v;
}

}  // namespace dcbf
