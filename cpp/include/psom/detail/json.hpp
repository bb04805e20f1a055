// A small strict JSON parser (RFC 8259) for the header of a psom model file.
//
// Strict on purpose: the header is written by json.dumps, so anything outside
// the RFC (NaN, Infinity, comments, trailing commas, lone surrogates,
// duplicate keys, control characters in strings, invalid UTF-8) marks a file
// that psom did not write, and is refused with a message naming the byte
// offset. Nesting is limited so a hostile header cannot exhaust the stack.
#pragma once

#include <charconv>
#include <cstddef>
#include <cstdint>
#include <set>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include "../errors.hpp"

namespace psom::detail {

struct Json {
    enum class Type { Null, Bool, Integer, Real, String, Array, Object };
    Type type = Type::Null;
    bool boolean = false;
    /// Integer: the value; `big` when the literal does not fit int64 (Python
    /// would hold it exactly; no psom size can be that large, so it is refused
    /// where a size is read).
    std::int64_t integer = 0;
    bool big = false;
    double real = 0.0;
    std::string string;
    std::vector<Json> array;
    std::vector<std::pair<std::string, Json>> object;
    /// The value's byte range in the parsed text (to keep a sub-document verbatim).
    std::size_t begin = 0, end = 0;

    const Json* find(std::string_view key) const {
        if (type != Type::Object) return nullptr;
        for (const auto& kv : object)
            if (kv.first == key) return &kv.second;
        return nullptr;
    }
    bool is_int() const { return type == Type::Integer; }

    static const char* type_name(Type t) {
        switch (t) {
            case Type::Null: return "null";
            case Type::Bool: return "a boolean";
            case Type::Integer: return "an integer";
            case Type::Real: return "a real number";
            case Type::String: return "a string";
            case Type::Array: return "an array";
            case Type::Object: return "an object";
        }
        return "?";
    }
    const char* type_name() const { return type_name(type); }
};

class JsonParser {
public:
    static constexpr int max_depth = 256;

    /// Parse `text` (one JSON value, optional surrounding whitespace). Throws
    /// ModelFileError("<what>: ... at byte N") on any deviation.
    static Json parse(std::string_view text, const std::string& what) {
        JsonParser p(text, what);
        p.check_utf8();
        p.skip_ws();
        Json v = p.value(0);
        p.skip_ws();
        if (p.pos_ != text.size()) p.fail("data after the JSON value");
        return v;
    }

private:
    JsonParser(std::string_view text, const std::string& what) : s_(text), what_(what) {}

    [[noreturn]] void fail(const std::string& why) const {
        throw ModelFileError(what_ + " is not valid JSON (" + why + " at byte " +
                             std::to_string(pos_) + ")");
    }

    // Python decodes the header with the strict UTF-8 codec: no overlong forms,
    // no encoded surrogates, nothing above U+10FFFF.
    void check_utf8() {
        const auto* u = reinterpret_cast<const unsigned char*>(s_.data());
        const std::size_t n = s_.size();
        for (std::size_t i = 0; i < n;) {
            const unsigned c = u[i];
            std::size_t len;
            std::uint32_t cp;
            if (c < 0x80) { ++i; continue; }
            if (c >= 0xC2 && c <= 0xDF) { len = 2; cp = c & 0x1F; }
            else if (c >= 0xE0 && c <= 0xEF) { len = 3; cp = c & 0x0F; }
            else if (c >= 0xF0 && c <= 0xF4) { len = 4; cp = c & 0x07; }
            else { pos_ = i; fail("invalid UTF-8"); }
            if (i + len > n) { pos_ = i; fail("truncated UTF-8 sequence"); }
            for (std::size_t k = 1; k < len; ++k) {
                if ((u[i + k] & 0xC0) != 0x80) { pos_ = i; fail("invalid UTF-8"); }
                cp = (cp << 6) | (u[i + k] & 0x3F);
            }
            if ((len == 3 && cp < 0x800) || (len == 4 && (cp < 0x10000 || cp > 0x10FFFF)) ||
                (cp >= 0xD800 && cp <= 0xDFFF)) {
                pos_ = i;
                fail("invalid UTF-8");
            }
            i += len;
        }
    }

    void skip_ws() {
        while (pos_ < s_.size() &&
               (s_[pos_] == ' ' || s_[pos_] == '\t' || s_[pos_] == '\n' || s_[pos_] == '\r'))
            ++pos_;
    }

    bool literal(std::string_view word) {
        if (s_.substr(pos_, word.size()) == word) {
            pos_ += word.size();
            return true;
        }
        return false;
    }

    Json value(int depth) {
        if (depth > max_depth) fail("nesting deeper than " + std::to_string(max_depth));
        if (pos_ >= s_.size()) fail("unexpected end");
        Json v;
        v.begin = pos_;
        const char c = s_[pos_];
        if (c == '{') {
            v.type = Json::Type::Object;
            std::set<std::string> keys;  // repeated keys: O(log n) each, however many
            ++pos_;
            skip_ws();
            if (pos_ < s_.size() && s_[pos_] == '}') {
                ++pos_;
            } else {
                for (;;) {
                    skip_ws();
                    if (pos_ >= s_.size() || s_[pos_] != '"') fail("expected a string key");
                    std::string key = string();
                    if (!keys.insert(key).second) fail("duplicate key \"" + key + "\"");
                    skip_ws();
                    if (pos_ >= s_.size() || s_[pos_] != ':') fail("expected ':'");
                    ++pos_;
                    skip_ws();
                    Json item = value(depth + 1);
                    v.object.emplace_back(std::move(key), std::move(item));
                    skip_ws();
                    if (pos_ < s_.size() && s_[pos_] == ',') { ++pos_; continue; }
                    if (pos_ < s_.size() && s_[pos_] == '}') { ++pos_; break; }
                    fail("expected ',' or '}'");
                }
            }
        } else if (c == '[') {
            v.type = Json::Type::Array;
            ++pos_;
            skip_ws();
            if (pos_ < s_.size() && s_[pos_] == ']') {
                ++pos_;
            } else {
                for (;;) {
                    skip_ws();
                    v.array.push_back(value(depth + 1));
                    skip_ws();
                    if (pos_ < s_.size() && s_[pos_] == ',') { ++pos_; continue; }
                    if (pos_ < s_.size() && s_[pos_] == ']') { ++pos_; break; }
                    fail("expected ',' or ']'");
                }
            }
        } else if (c == '"') {
            v.type = Json::Type::String;
            v.string = string();
        } else if (literal("true")) {
            v.type = Json::Type::Bool;
            v.boolean = true;
        } else if (literal("false")) {
            v.type = Json::Type::Bool;
        } else if (literal("null")) {
            v.type = Json::Type::Null;
        } else if (c == '-' || (c >= '0' && c <= '9')) {
            number(v);
        } else {
            fail("unexpected character");
        }
        v.end = pos_;
        return v;
    }

    static bool digit(char c) { return c >= '0' && c <= '9'; }

    void number(Json& v) {
        const std::size_t start = pos_;
        bool integral = true;
        if (s_[pos_] == '-') ++pos_;
        if (pos_ >= s_.size() || !digit(s_[pos_])) fail("malformed number");
        if (s_[pos_] == '0') {
            ++pos_;
        } else {
            while (pos_ < s_.size() && digit(s_[pos_])) ++pos_;
        }
        if (pos_ < s_.size() && s_[pos_] == '.') {
            integral = false;
            ++pos_;
            if (pos_ >= s_.size() || !digit(s_[pos_])) fail("malformed number");
            while (pos_ < s_.size() && digit(s_[pos_])) ++pos_;
        }
        if (pos_ < s_.size() && (s_[pos_] == 'e' || s_[pos_] == 'E')) {
            integral = false;
            ++pos_;
            if (pos_ < s_.size() && (s_[pos_] == '+' || s_[pos_] == '-')) ++pos_;
            if (pos_ >= s_.size() || !digit(s_[pos_])) fail("malformed number");
            while (pos_ < s_.size() && digit(s_[pos_])) ++pos_;
        }
        const char* first = s_.data() + start;
        const char* last = s_.data() + pos_;
        if (integral) {
            v.type = Json::Type::Integer;
            auto r = std::from_chars(first, last, v.integer);
            if (r.ec == std::errc::result_out_of_range) v.big = true;
            else if (r.ec != std::errc() || r.ptr != last) fail("malformed number");
        } else {
            v.type = Json::Type::Real;
            // from_chars is locale-independent (strtod would read "1,5" in some locales)
            auto r = std::from_chars(first, last, v.real);
            if (r.ec == std::errc::result_out_of_range) {
                // Python gives inf (or 0) for out-of-range literals; psom never writes them
                fail("number out of range");
            }
            if (r.ec != std::errc() || r.ptr != last) fail("malformed number");
        }
    }

    unsigned hex4() {
        if (pos_ + 4 > s_.size()) fail("truncated \\u escape");
        unsigned cp = 0;
        for (int i = 0; i < 4; ++i) {
            const char h = s_[pos_++];
            cp <<= 4;
            if (h >= '0' && h <= '9') cp |= unsigned(h - '0');
            else if (h >= 'a' && h <= 'f') cp |= unsigned(h - 'a' + 10);
            else if (h >= 'A' && h <= 'F') cp |= unsigned(h - 'A' + 10);
            else fail("malformed \\u escape");
        }
        return cp;
    }

    static void put_utf8(std::string& out, std::uint32_t cp) {
        if (cp < 0x80) {
            out.push_back(char(cp));
        } else if (cp < 0x800) {
            out.push_back(char(0xC0 | (cp >> 6)));
            out.push_back(char(0x80 | (cp & 0x3F)));
        } else if (cp < 0x10000) {
            out.push_back(char(0xE0 | (cp >> 12)));
            out.push_back(char(0x80 | ((cp >> 6) & 0x3F)));
            out.push_back(char(0x80 | (cp & 0x3F)));
        } else {
            out.push_back(char(0xF0 | (cp >> 18)));
            out.push_back(char(0x80 | ((cp >> 12) & 0x3F)));
            out.push_back(char(0x80 | ((cp >> 6) & 0x3F)));
            out.push_back(char(0x80 | (cp & 0x3F)));
        }
    }

    std::string string() {
        ++pos_;  // opening quote
        std::string out;
        for (;;) {
            if (pos_ >= s_.size()) fail("unterminated string");
            const char c = s_[pos_];
            if (c == '"') { ++pos_; return out; }
            if (static_cast<unsigned char>(c) < 0x20) fail("control character in a string");
            if (c != '\\') { out.push_back(c); ++pos_; continue; }
            if (++pos_ >= s_.size()) fail("unterminated string");
            const char e = s_[pos_++];
            switch (e) {
                case '"': out.push_back('"'); break;
                case '\\': out.push_back('\\'); break;
                case '/': out.push_back('/'); break;
                case 'b': out.push_back('\b'); break;
                case 'f': out.push_back('\f'); break;
                case 'n': out.push_back('\n'); break;
                case 'r': out.push_back('\r'); break;
                case 't': out.push_back('\t'); break;
                case 'u': {
                    std::uint32_t cp = hex4();
                    if (cp >= 0xD800 && cp <= 0xDBFF) {
                        if (s_.substr(pos_, 2) != "\\u") fail("lone surrogate escape");
                        pos_ += 2;
                        const std::uint32_t lo = hex4();
                        if (lo < 0xDC00 || lo > 0xDFFF) fail("lone surrogate escape");
                        cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
                    } else if (cp >= 0xDC00 && cp <= 0xDFFF) {
                        fail("lone surrogate escape");
                    }
                    put_utf8(out, cp);
                    break;
                }
                default: fail("invalid escape");
            }
        }
    }

    std::string_view s_;
    const std::string& what_;
    std::size_t pos_ = 0;
};

}  // namespace psom::detail
