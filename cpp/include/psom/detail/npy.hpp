// Strict reader of .npy headers (format versions 1.0 and 2.0, as numpy.save
// writes them): the dtype string, the memory order and the shape. The header
// is a Python dict literal; only the form numpy writes is accepted (three keys,
// quoted strings without escapes, True/False, a tuple of decimal integers).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "../errors.hpp"
#include "zip.hpp"

namespace psom::detail {

struct NpyHeader {
    std::string descr;
    bool fortran = false;
    std::vector<std::uint64_t> shape;
};

class NpyHeaderParser {
public:
    /// numpy refuses .npy headers longer than this (numpy.lib.format's max_header_size).
    static constexpr std::size_t max_header_size = 10000;

    /// Read the magic, version and header dict of a .npy member; the reader is
    /// left at the first data byte.
    static NpyHeader read(ZipArchive::Reader& in, const std::string& where,
                          const std::string& member) {
        unsigned char magic[8];
        if (in.remaining() < 8) truncated(where, member);
        in.read(magic, 8);
        static const unsigned char expect[6] = {0x93, 'N', 'U', 'M', 'P', 'Y'};
        for (int i = 0; i < 6; ++i)
            if (magic[i] != expect[i])
                throw ModelFileError(where + " is corrupt or truncated: member '" + member +
                                     "' is not a .npy array (bad magic string)");
        std::size_t len = 0;
        if (magic[6] == 1 && magic[7] == 0) {
            unsigned char b[2];
            if (in.remaining() < 2) truncated(where, member);
            in.read(b, 2);
            len = le16(b);
        } else if (magic[6] == 2 && magic[7] == 0) {
            unsigned char b[4];
            if (in.remaining() < 4) truncated(where, member);
            in.read(b, 4);
            len = le32(b);
        } else {
            throw ModelFileError(where + ": member '" + member + "' has .npy version (" +
                                 std::to_string(magic[6]) + ", " + std::to_string(magic[7]) +
                                 ")");
        }
        if (len > max_header_size)
            throw ModelFileError(where + " is corrupt or truncated: member '" + member +
                                 "' has a .npy header of " + std::to_string(len) +
                                 " bytes (numpy reads at most " +
                                 std::to_string(max_header_size) + ")");
        if (in.remaining() < len) truncated(where, member);
        std::string text(len, '\0');
        if (len) in.read(text.data(), len);
        NpyHeaderParser p(text, where, member);
        return p.dict();
    }

private:
    NpyHeaderParser(const std::string& s, const std::string& where, const std::string& member)
        : s_(s), where_(where), member_(member) {}

    [[noreturn]] static void truncated(const std::string& where, const std::string& member) {
        throw ModelFileError(where + " is corrupt or truncated: member '" + member +
                             "' ends inside its .npy header");
    }
    [[noreturn]] void fail(const std::string& why) const {
        throw ModelFileError(where_ + " is corrupt or truncated: member '" + member_ +
                             "' has a malformed .npy header (" + why + ")");
    }

    void ws() {
        while (i_ < s_.size() && (s_[i_] == ' ' || s_[i_] == '\t' || s_[i_] == '\n' ||
                                  s_[i_] == '\r' || s_[i_] == '\f' || s_[i_] == '\v'))
            ++i_;
    }
    bool eat(char c) {
        ws();
        if (i_ < s_.size() && s_[i_] == c) {
            ++i_;
            return true;
        }
        return false;
    }
    void expect(char c) {
        if (!eat(c)) fail(std::string("expected '") + c + "'");
    }
    std::string str() {
        ws();
        if (i_ >= s_.size() || (s_[i_] != '\'' && s_[i_] != '"')) fail("expected a string");
        const char q = s_[i_++];
        std::string out;
        while (i_ < s_.size() && s_[i_] != q) {
            if (s_[i_] == '\\' || s_[i_] == '\n') fail("escape or newline in a string");
            out.push_back(s_[i_++]);
        }
        if (i_ >= s_.size()) fail("unterminated string");
        ++i_;
        return out;
    }
    bool boolean() {
        ws();
        if (s_.compare(i_, 4, "True") == 0) { i_ += 4; return true; }
        if (s_.compare(i_, 5, "False") == 0) { i_ += 5; return false; }
        fail("fortran_order must be True or False");
    }
    std::uint64_t integer() {
        ws();
        if (i_ >= s_.size() || s_[i_] < '0' || s_[i_] > '9') fail("shape must hold non-negative integers");
        std::uint64_t v = 0;
        while (i_ < s_.size() && s_[i_] >= '0' && s_[i_] <= '9') {
            const std::uint64_t digit = std::uint64_t(s_[i_++] - '0');
            if (v > (UINT64_MAX - digit) / 10) fail("a dimension is too large");
            v = v * 10 + digit;
        }
        return v;
    }
    std::vector<std::uint64_t> shape() {
        expect('(');
        std::vector<std::uint64_t> dims;
        if (eat(')')) return dims;
        bool comma = false;
        for (;;) {
            dims.push_back(integer());
            if (dims.size() > 64) fail("too many dimensions");
            comma = eat(',');
            if (eat(')')) break;
            if (!comma) fail("expected ',' or ')' in the shape");
        }
        // "(3)" is the integer 3 in Python, not a tuple: numpy refuses it
        if (dims.size() == 1 && !comma) fail("shape is not a tuple");
        return dims;
    }
    NpyHeader dict() {
        NpyHeader h;
        bool seen[3] = {false, false, false};
        expect('{');
        for (;;) {
            if (eat('}')) break;
            const std::string key = str();
            expect(':');
            int k = key == "descr" ? 0 : key == "fortran_order" ? 1 : key == "shape" ? 2 : -1;
            if (k < 0) fail("unexpected key '" + key + "'");
            if (seen[k]) fail("repeated key '" + key + "'");
            seen[k] = true;
            if (k == 0) h.descr = str();
            else if (k == 1) h.fortran = boolean();
            else h.shape = shape();
            if (eat('}')) break;
            expect(',');
        }
        if (!(seen[0] && seen[1] && seen[2]))
            fail("it must hold the keys 'descr', 'fortran_order' and 'shape'");
        ws();
        if (i_ != s_.size()) fail("data after the dict");
        return h;
    }

    const std::string& s_;
    const std::string& where_;
    const std::string& member_;
    std::size_t i_ = 0;
};

}  // namespace psom::detail
