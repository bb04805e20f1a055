// Test helper for tests/test_cpp_api.py: load each model file named on the
// command line with the C++ API (psom::load_model) and print one JSON line per
// file: what was loaded (doubles as the hex of their little-endian bytes, so
// Python compares them exactly), or the exception's type and message.
#include <psom/psom.hpp>

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

namespace {

std::string quote(const std::string& s) {
    std::string out = "\"";
    for (unsigned char c : s) {
        if (c == '"' || c == '\\') {
            out += '\\';
            out += static_cast<char>(c);
        } else if (c < 0x20 || c >= 0x7F) {
            char buf[8];
            std::snprintf(buf, sizeof buf, "\\u%04x", c);
            out += buf;
        } else {
            out += static_cast<char>(c);
        }
    }
    return out + "\"";
}

std::string hex(const std::vector<double>& v) {
    static const char* digits = "0123456789abcdef";
    std::string out = "\"";
    for (double x : v) {
        unsigned char b[8];
        std::memcpy(b, &x, 8);  // the test machines are little-endian, as the files are
        for (unsigned char c : b) {
            out += digits[c >> 4];
            out += digits[c & 15];
        }
    }
    return out + "\"";
}

template <class T>
std::string ints(const std::vector<T>& v) {
    std::string out = "[";
    for (std::size_t i = 0; i < v.size(); ++i) out += (i ? "," : "") + std::to_string(v[i]);
    return out + "]";
}

}  // namespace

int main(int argc, char** argv) {
    psom::LoadOptions options;
    int first = 1;
    if (argc > 2 && std::strcmp(argv[1], "--memory-limit") == 0) {
        options.memory_limit = std::stoull(argv[2]);
        first = 3;
    }
    for (int i = first; i < argc; ++i) {
        try {
            const psom::Model model = psom::load_model(argv[i], options);
            std::string names = "null";
            if (model.has_names()) {
                names = "[";
                for (std::size_t k = 0; k < model.names.size(); ++k)
                    names += (k ? "," : "") + quote(model.names[k]);
                names += "]";
            }
            std::string nodes = "[";
            for (std::size_t v = 0; v < model.nodes.size(); ++v)
                nodes += (v ? "," : "") + hex(model.nodes[v]);
            nodes += "]";
            std::printf(
                "{\"ok\":true,\"class\":%s,\"version\":%d,\"m\":%zu,\"d\":%zu,\"shape\":%s,"
                "\"names\":%s,\"weights\":%s,\"nodes\":%s,\"domain\":%s,"
                "\"parameter_components\":%s,\"metadata\":%s,\"subgrid\":%s,\"selection\":%s}\n",
                quote(model.class_name).c_str(), model.format_version, model.m, model.d,
                ints(model.shape).c_str(), names.c_str(), hex(model.weights).c_str(),
                nodes.c_str(), hex(model.domain).c_str(),
                ints(model.parameter_components).c_str(), model.metadata_json.c_str(),
                ints(model.subgrid).c_str(), quote(model.selection).c_str());
        } catch (const psom::ModelFileError& e) {
            std::printf("{\"ok\":false,\"type\":\"ModelFileError\",\"message\":%s}\n",
                        quote(e.what()).c_str());
        } catch (const psom::ResourceError& e) {
            std::printf("{\"ok\":false,\"type\":\"ResourceError\",\"message\":%s}\n",
                        quote(e.what()).c_str());
        }
        // anything else (std::bad_alloc, a logic error) escapes: the test sees the crash
    }
    return 0;
}
