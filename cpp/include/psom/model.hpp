// psom C++ API: load a model that Python trained and saved with psom.save.
//
//     psom::Model model = psom::load_model("arm.npz");
//
// The file format (src/psom/persistence.py): a zip archive of uncompressed
// .npy members, `header.npy` holding UTF-8 JSON {"format": "psom-model",
// "version", "class", "state", "arrays": {name: {dtype, shape, sha256}}}, and
// one member per listed array (weights, node0..node{m-1}, domain; a KernelPSOM: centres,
// samples, scales, unit_inverse_scales, domain).
//
// Loading validates the file the way psom.load does, so a file Python refuses
// is refused here as well: a regular file holding exactly one zip archive and
// nothing else; exactly the members the header lists, each of its declared
// dtype (plain numeric only) and shape; sizes checked against the member
// before anything is allocated; every member's CRC-32 and every array's
// SHA-256; then the model class's own checks (strictly increasing finite node
// axes, finite weights, distinct names, a valid domain, the Local-PSOM window
// rule; a KernelPSOM's distinct finite samples spread over every axis, its family,
// scales, nugget and degree, and the kernel system solved again from the samples, with
// psom.load's solvability checks). Any failure throws psom::ModelFileError naming the file and what is
// wrong (psom::ResourceError for an array above the memory limit). Nothing in
// the file is executed. The checksums detect corruption, not tampering: load
// only files from sources you trust.
//
// Loading allocates (it is not for the real-time loop); the loaded Model is
// immutable data that the completion engine reads.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "completion.hpp"
#include "detail/checksum.hpp"
#include "detail/json.hpp"
#include "detail/npy.hpp"
#include "detail/zip.hpp"
#include "errors.hpp"
#include "kernel.hpp"
#include "local.hpp"

namespace psom {

/// A parsed JSON value (the model's metadata): type, boolean, integer (with `big` when
/// beyond int64), real, string, array, object (in file order); `find(key)` looks up a
/// member of an object (nullptr when absent).
using Json = detail::Json;

/// The model file format this loader reads (psom.persistence.FORMAT / FORMAT_VERSION).
inline constexpr const char* model_format = "psom-model";
inline constexpr int model_format_version = 2;

struct LoadOptions {
    /// Largest array (in bytes, as stored and as float64) the loader allocates;
    /// psom's default memory limit (psom.set_memory_limit). nullopt: no limit.
    std::optional<std::uint64_t> memory_limit = std::uint64_t(4) << 30;
};

/// A PSOM, Local-PSOM or kernel manifold (KernelPSOM) as saved by Python: plain data,
/// validated.
struct Model {
    /// "PSOM", "LocalPSOM" or "KernelPSOM" (the Python class that saved it).
    std::string class_name;
    /// Format version of the file (1 or 2; version 1 files get the node box as domain).
    int format_version = 0;
    /// Parameter manifold dimension m and embedding dimension d.
    std::size_t m = 0, d = 0;
    /// Lattice shape (n_1, ..., n_m); a KernelPSOM: (N), its number of samples.
    std::vector<std::size_t> shape;
    /// Reference vectors, (n_1 * ... * n_m) x d, row-major, lattice in C order
    /// (the last axis fastest): weights[(flat node index) * d + k]. A KernelPSOM: its
    /// samples, N x d, in the file's order.
    std::vector<double> weights;
    /// Node positions per axis, each strictly increasing, n_v of them (empty for a
    /// KernelPSOM: its centres are scattered).
    std::vector<std::vector<double>> nodes;
    /// Working range per axis, m x 2 row-major: (lo, hi) of axis v at [2v], [2v+1].
    std::vector<double> domain;
    /// Component names (d of them), or empty when the model has none.
    std::vector<std::string> names;
    /// Per axis the first component whose reference values are that axis' node
    /// coordinates (psom.PSOM.parameter_components), or -1.
    std::vector<std::ptrdiff_t> parameter_components;
    /// The model's metadata dict as its JSON text ("{}" when it has none).
    std::string metadata_json = "{}";
    /// Local-PSOM only (empty for a PSOM): sub-grid size per axis, and the
    /// window rule ("centred", "shift", "lower" or "upper"; "auto" is resolved).
    std::vector<std::size_t> subgrid;
    std::string selection;
    /// KernelPSOM only (empty otherwise): the samples' locations (the centres, N x m), the
    /// radial family, length scales per axis (parameter units, as psom's evaluator uses
    /// them), the nugget and polynomial degree, and the expansion solved at load from the
    /// samples as psom.load solves it: kernel coefficients (N x d) and polynomial (q x d),
    /// zero in the parameter components; the samples' box (the monomials' scaling).
    std::vector<double> centres;
    KernelFamily family = KernelFamily::gaussian;
    std::vector<double> scales;
    double noise = 0.0;
    int degree = 0;
    std::vector<double> coefficients, polynomial;
    std::size_t polynomial_terms = 0;
    std::vector<double> sample_lo, sample_hi;

    bool is_local() const { return class_name == "LocalPSOM"; }
    bool is_kernel() const { return class_name == "KernelPSOM"; }
    /// The metadata parsed (an object; its members as Python's model.metadata holds them).
    Json metadata() const { return detail::JsonParser::parse(metadata_json, "the model's metadata"); }
    bool has_names() const { return !names.empty(); }
    std::size_t node_count() const { return d ? weights.size() / d : 0; }

    /// The lattice as the completion engine's Manifold (PSOM models; the default
    /// metric, margin box and parameter components as psom.PSOM prepares them):
    ///     auto ik = model.manifold().prepare(model.columns({"rx", "ry", "rz"}));
    /// A Local-PSOM searches windows of its lattice, which a Manifold does not:
    /// for one this throws psom::Error (use local_completion) rather than answer
    /// differently from Python.
    Manifold manifold() const {
        if (is_kernel())
            throw Error("this model is a KernelPSOM: complete it with "
                        "psom::Model::kernel_completion");
        if (is_local())
            throw Error("this model is a LocalPSOM: complete it with "
                        "psom::Model::local_completion (psom::Model::manifold would search "
                        "the whole lattice and answer differently from Python)");
        return whole_lattice();
    }

    /// A Local-PSOM's completion from the given components ``inputs`` (as
    /// psom.LocalPSOM.complete with its default starts: the default metric, the margin box
    /// around the domain, ``margin`` < 0 for none); throws psom::Error for a PSOM.
    LocalCompletion local_completion(const std::vector<index_t>& inputs,
                                     const CompletionOptions& options = {},
                                     double margin = 0.1) const {
        if (!is_local())
            throw Error(is_kernel() ? "this model is a KernelPSOM: complete it with "
                                      "psom::Model::kernel_completion"
                                    : "this model is a PSOM: complete it with "
                                      "psom::Model::manifold");
        const WindowRule rule = selection == "centred" ? WindowRule::centred
                                : selection == "shift" ? WindowRule::shift
                                : selection == "lower" ? WindowRule::lower
                                                       : WindowRule::upper;
        const Manifold lattice = whole_lattice();  // for the default metric
        std::vector<double> lo(m), hi(m), lower(m), upper(m), reference;
        const double inf = std::numeric_limits<double>::infinity();
        for (std::size_t v = 0; v < m; ++v) {
            lo[v] = domain[2 * v];
            hi[v] = domain[2 * v + 1];
            lower[v] = margin < 0 ? -inf : lo[v] - margin * (hi[v] - lo[v]);
            upper[v] = margin < 0 ? inf : hi[v] + margin * (hi[v] - lo[v]);
        }
        for (index_t c : inputs) {
            if (c < 0 || static_cast<std::size_t>(c) >= d)
                throw Error("inputs: component indices below d = " + std::to_string(d));
            reference.push_back(lattice.metric_weights()[static_cast<std::size_t>(c)]);
        }
        std::vector<index_t> widths(subgrid.begin(), subgrid.end());
        return LocalCompletion(nodes, widths, rule, weights, static_cast<index_t>(d), inputs,
                               std::move(lo), std::move(hi), std::move(lower), std::move(upper),
                               std::move(reference), options);
    }

    /// A KernelPSOM's completion from the given components ``inputs`` (as
    /// psom.KernelPSOM.complete with its default start, retries=0: the nearest sample in
    /// the default metric, 1 / span^2 per component; the margin box around the domain,
    /// ``margin`` < 0 for none, intersected with ``bounds_lo`` / ``bounds_hi`` (empty or
    /// one per axis); parameter components copied). Throws psom::Error for a lattice.
    PreparedCompletion kernel_completion(const std::vector<index_t>& inputs,
                                         const CompletionOptions& options = {},
                                         double margin = 0.1,
                                         const std::vector<double>& bounds_lo = {},
                                         const std::vector<double>& bounds_hi = {}) const {
        if (!is_kernel())
            throw Error("this model is a " + class_name + ": complete it with " +
                        (is_local() ? "psom::Model::local_completion"
                                    : "psom::Model::manifold"));
        const index_t N = static_cast<index_t>(shape.at(0)), mm = static_cast<index_t>(m),
                      dd = static_cast<index_t>(d), q = static_cast<index_t>(polynomial_terms);
        for (index_t c : inputs)
            if (c < 0 || c >= dd) throw Error("inputs: component indices below d = " + std::to_string(d));
        if (inputs.empty()) throw Error("inputs: at least one given component");
        std::vector<index_t> axis_of(static_cast<std::size_t>(dd), -1);
        for (std::size_t v = 0; v < m; ++v)
            if (parameter_components[v] >= 0) axis_of[static_cast<std::size_t>(parameter_components[v])] = static_cast<index_t>(v);
        std::vector<double> offset(m), half(m);
        for (std::size_t v = 0; v < m; ++v) {
            offset[v] = 0.5 * (sample_lo[v] + sample_hi[v]);
            half[v] = 0.5 * (sample_hi[v] - sample_lo[v]);
        }
        auto evaluator = [&](const std::vector<index_t>& cols) {
            const index_t kk = static_cast<index_t>(cols.size());
            std::vector<double> C(static_cast<std::size_t>(N * kk)), B(static_cast<std::size_t>(q * kk));
            std::vector<index_t> axes(static_cast<std::size_t>(kk));
            for (index_t j = 0; j < kk; ++j) {
                const index_t c = cols[static_cast<std::size_t>(j)];
                for (index_t i = 0; i < N; ++i) C[i * kk + j] = coefficients[i * dd + c];
                for (index_t t = 0; t < q; ++t) B[t * kk + j] = polynomial[t * dd + c];
                axes[j] = axis_of[static_cast<std::size_t>(c)];
            }
            return std::make_shared<const KernelEvaluator>(
                family, N, mm, kk, centres.data(), scales.data(), C.data(), q, B.data(),
                offset.data(), half.data(), axes.data());
        };
        CompletionSpec spec;
        spec.d = dd;
        spec.position = inputs;
        spec.parameter = axis_of;
        for (index_t j = 0; j < dd; ++j)
            if (axis_of[static_cast<std::size_t>(j)] < 0) spec.evaluated.push_back(j);
        spec.search = evaluator(inputs);
        spec.output = spec.evaluated == inputs ? spec.search : evaluator(spec.evaluated);
        spec.options = options;
        spec.options.border_shift = false;
        spec.options.gain_ratio = true;  // the kernel search's damping (as psom._kernel's)
        const Manifold metric_source = kernel_metric_source();
        const double inf = std::numeric_limits<double>::infinity();
        for (std::size_t v = 0; v < m; ++v) {
            const double lo = domain[2 * v], hi = domain[2 * v + 1];
            spec.axes.push_back({lo, hi});  // no lattice: only the (unused) border shifts
            spec.domain_lo.push_back(lo);
            spec.domain_hi.push_back(hi);
            spec.spans.push_back(sample_hi[v] - sample_lo[v]);
            double lower = margin < 0 ? -inf : lo - margin * (hi - lo);
            double upper = margin < 0 ? inf : hi + margin * (hi - lo);
            if (!bounds_lo.empty()) lower = std::max(lower, bounds_lo.at(v));
            if (!bounds_hi.empty()) upper = std::min(upper, bounds_hi.at(v));
            if (lower > upper) throw Error("bounds do not overlap the search box");
            spec.lower.push_back(lower);
            spec.upper.push_back(upper);
        }
        // start from the nearest sample (scattered start nodes, ranked on the inputs)
        spec.start_nodes = centres;
        for (index_t i = 0; i < N; ++i)
            for (index_t c : inputs) spec.node_weights.push_back(weights[i * dd + c]);
        for (index_t c : inputs) spec.reference.push_back(metric_source.metric_weights()[static_cast<std::size_t>(c)]);
        return PreparedCompletion(std::move(spec));
    }

    /// The default metric of every component (1 / span^2 over the nodes or samples, 1
    /// where constant; Eq. 8.3), as Python's model.metric_weights.
    std::vector<double> metric_weights() const {
        return is_kernel() ? kernel_metric_source().metric_weights() : whole_lattice().metric_weights();
    }

 private:
    // the samples as a one-axis "lattice" of N nodes: only its metric is used
    Manifold kernel_metric_source() const {
        std::vector<double> axis(shape.at(0));
        for (std::size_t i = 0; i < axis.size(); ++i) axis[i] = static_cast<double>(i);
        return Manifold({axis}, weights, static_cast<index_t>(d));
    }

    Manifold whole_lattice() const {
        std::vector<double> lo(m), hi(m);
        for (std::size_t v = 0; v < m; ++v) {
            lo[v] = domain[2 * v];
            hi[v] = domain[2 * v + 1];
        }
        return Manifold(nodes, weights, static_cast<index_t>(d), std::move(lo), std::move(hi));
    }

 public:
    /// Column indices of the named components, in the order given (for
    /// Manifold::prepare); throws psom::Error naming an unknown one.
    std::vector<index_t> columns(const std::vector<std::string>& which) const {
        std::vector<index_t> out;
        for (const auto& name : which) out.push_back(static_cast<index_t>(component(name)));
        return out;
    }

    /// Index of the component called `name`; throws psom::Error if there is none.
    std::size_t component(std::string_view name) const {
        for (std::size_t k = 0; k < names.size(); ++k)
            if (names[k] == name) return k;
        std::string known;
        for (const auto& n : names) known += (known.empty() ? "" : ", ") + n;
        throw Error("no component named '" + std::string(name) + "'; the model's components are " +
                    (names.empty() ? std::string("unnamed") : "[" + known + "]"));
    }
};

namespace detail {

inline bool little_endian() {
    const std::uint16_t one = 1;
    unsigned char b;
    std::memcpy(&b, &one, 1);
    return b == 1;
}

/// One array member as read: converted to float64 (as psom's real_array does).
struct LoadedArray {
    std::vector<std::uint64_t> shape;
    std::vector<double> values;
};

struct ArraySpec {
    std::string name;
    std::string dtype;
    std::vector<std::uint64_t> shape;
    bool big = false;  // a dimension beyond 64 bits (never equal to a real shape)
    std::string sha256;
};

inline std::string show_shape(const std::vector<std::uint64_t>& s) {
    std::string out = "(";
    for (std::size_t i = 0; i < s.size(); ++i) out += (i ? ", " : "") + std::to_string(s[i]);
    if (s.size() == 1) out += ",";
    return out + ")";
}

class ModelLoader {
public:
    ModelLoader(const std::string& path, const LoadOptions& options)
        : file_(path), where_(path), options_(options) {}

    Model load() {
        ZipArchive archive(file_);
        // members by stem (name without ".npy"): lookups stay O(log n) however many
        // members a hostile directory lists (up to ~20k fit its 1 MiB)
        std::map<std::string, const ZipMember*> members;
        for (const ZipMember& m : archive.members()) {
            if (m.name.size() < 4 || m.name.compare(m.name.size() - 4, 4, ".npy") != 0)
                throw ModelFileError(where_ + ": unexpected archive member '" + m.name + "'");
            if (m.method != 0 || m.size > file_.size() || m.compressed != m.size)
                throw ModelFileError(where_ + ": member '" + m.name + "' is compressed or larger "
                                     "than the file; psom writes stored members only");
            if (!members.emplace(m.name.substr(0, m.name.size() - 4), &m).second)
                throw ModelFileError(where_ + ": archive member '" + m.name + "' appears twice");
        }
        const auto header_member = members.find("header");
        if (header_member == members.end())
            throw ModelFileError(where_ + " is not a psom model file (no header member)");
        header_source_ = read_header_member(*header_member->second);
        const Json header = JsonParser::parse(header_source_, where_ + ": the header");
        std::vector<ArraySpec> table = check_header(header);

        std::vector<std::string> missing, extra;
        std::set<std::string> listed;
        for (const ArraySpec& spec : table) {
            listed.insert(spec.name);
            if (members.count(spec.name) == 0) missing.push_back(spec.name);
        }
        for (const auto& entry : members)
            if (entry.first != "header" && listed.count(entry.first) == 0)
                extra.push_back(entry.first);
        if (!missing.empty() || !extra.empty())
            throw ModelFileError(where_ + ": archive members do not match the header (missing " +
                                 list(missing) + ", unexpected " + list(extra) + ")");
        for (const ArraySpec& spec : table)
            arrays_.emplace(spec.name, read_array(*members.at(spec.name), spec));
        return build(header);
    }

private:
    static std::string list(std::vector<std::string> items) {
        std::sort(items.begin(), items.end());
        std::string out = "[";
        for (std::size_t i = 0; i < items.size(); ++i) out += (i ? ", '" : "'") + items[i] + "'";
        return out + "]";
    }

    void check_memory(std::uint64_t nbytes, const std::string& what) const {
        if (options_.memory_limit && nbytes > *options_.memory_limit)
            throw ResourceError(what + " would take " + std::to_string(nbytes) +
                                " bytes, above the memory limit of " +
                                std::to_string(*options_.memory_limit) +
                                " bytes (LoadOptions::memory_limit)");
    }

    // Bytes the member's data must hold, or throws when the product overflows.
    std::uint64_t data_bytes(const std::vector<std::uint64_t>& shape, std::uint64_t itemsize,
                             const ZipMember& m, std::uint64_t held) const {
        std::uint64_t count = 1;
        bool overflow = false;
        for (std::uint64_t n : shape) {
            if (n != 0 && count > std::numeric_limits<std::uint64_t>::max() / n) overflow = true;
            else count *= n;
        }
        if (!overflow && count > std::numeric_limits<std::uint64_t>::max() / itemsize)
            overflow = true;
        for (std::uint64_t n : shape)
            if (n == 0) overflow = false;  // an empty array holds nothing, however long its axes
        if (overflow)
            throw ModelFileError(where_ + ": member '" + m.name + "' declares more than 2^64 "
                                 "bytes of data but holds " + std::to_string(held) +
                                 " (truncated)");
        return count * itemsize;
    }

    void check_held(const ZipMember& m, std::uint64_t nbytes, std::uint64_t held) const {
        if (nbytes != held)
            throw ModelFileError(where_ + ": member '" + m.name + "' declares " +
                                 std::to_string(nbytes) + " bytes of data but holds " +
                                 std::to_string(held) + " (" +
                                 (held > nbytes ? "larger than its header declares" : "truncated") +
                                 ")");
    }

    std::string read_header_member(const ZipMember& m) {
        ZipArchive::Reader in(file_, m);
        const NpyHeader h = NpyHeaderParser::read(in, where_, m.name);
        if (h.descr != "|u1" || h.fortran)
            throw ModelFileError(where_ + ": member '" + m.name + "' has dtype " + h.descr +
                                 " (fortran=" + (h.fortran ? "True" : "False") +
                                 "); expected C-ordered uint8");
        if (h.shape.size() != 1 || h.shape[0] > (1u << 20))
            throw ModelFileError(where_ + ": header member has shape " + show_shape(h.shape));
        check_held(m, h.shape[0], in.remaining());
        std::string text(static_cast<std::size_t>(h.shape[0]), '\0');
        if (!text.empty()) in.read(text.data(), text.size());
        return text;
    }

    [[noreturn]] void malformed(const std::string& name) const {
        throw ModelFileError(where_ + ": malformed header entry for array '" + name + "'");
    }

    std::vector<ArraySpec> check_header(const Json& header) {
        const Json* format = header.find("format");
        if (header.type != Json::Type::Object || !format || format->type != Json::Type::String ||
            format->string != model_format)
            throw ModelFileError(where_ + " is not a psom model file (header format is not '" +
                                 model_format + "')");
        const Json* version = header.find("version");
        if (!version || !version->is_int() || (!version->big && version->integer < 1) ||
            (version->big && text_at(*version).front() == '-'))
            throw ModelFileError(where_ + ": invalid format version " +
                                 (version ? std::string(text_at(*version)) : "None"));
        if (version->big || version->integer > model_format_version)
            throw ModelFileError(where_ + " uses format version " +
                                 std::string(version->big ? "(a huge number)"
                                                          : std::to_string(version->integer)) +
                                 ", newer than this psom reads (" +
                                 std::to_string(model_format_version) +
                                 "); upgrade psom to load it");
        version_ = static_cast<int>(version->integer);
        const Json* cls = header.find("class");
        if (!cls || cls->type != Json::Type::String ||
            (cls->string != "PSOM" && cls->string != "LocalPSOM" && cls->string != "MetaPSOM" &&
             cls->string != "KernelPSOM"))
            throw ModelFileError(where_ + ": unknown model class " +
                                 (cls && cls->type == Json::Type::String ? "'" + cls->string + "'"
                                                                         : std::string("(not a string)")) +
                                 "; known: ['KernelPSOM', 'LocalPSOM', 'MetaPSOM', 'PSOM']");
        if (cls->string == "MetaPSOM")
            throw ModelFileError(where_ + " holds a MetaPSOM; the C++ API loads PSOM and "
                                 "LocalPSOM models and KernelPSOM ones (complete a MetaPSOM's "
                                 "inner PSOM from Python, or save `meta.psom` on its own)");
        class_name_ = cls->string;
        const Json* state = header.find("state");
        const Json* arrays = header.find("arrays");
        if (!state || state->type != Json::Type::Object || !arrays ||
            arrays->type != Json::Type::Object)
            throw ModelFileError(where_ + ": header lacks the 'state' or 'arrays' table");
        std::vector<ArraySpec> table;
        for (const auto& [name, spec] : arrays->object) {
            if (name == "header" || spec.type != Json::Type::Object) malformed(name);
            const Json* dtype = spec.find("dtype");
            const Json* shape = spec.find("shape");
            const Json* sha = spec.find("sha256");
            if (!dtype || dtype->type != Json::Type::String ||
                (dtype->string != "<f8" && dtype->string != "<i8" && dtype->string != "|b1") ||
                !shape || shape->type != Json::Type::Array || shape->array.size() > 32 || !sha ||
                sha->type != Json::Type::String)
                malformed(name);
            ArraySpec s{name, dtype->string, {}, false, sha->string};
            for (const Json& n : shape->array) {
                if (!n.is_int()) malformed(name);
                if (n.big) {
                    // a literal beyond int64: negative ones are malformed, positive ones
                    // can never match a real member's shape
                    if (text_at(n).front() == '-') malformed(name);
                    s.big = true;
                    s.shape.push_back(0);
                } else {
                    if (n.integer < 0) malformed(name);
                    s.shape.push_back(static_cast<std::uint64_t>(n.integer));
                }
            }
            table.push_back(std::move(s));
        }
        return table;
    }

    std::string_view text_at(const Json& v) const {
        return std::string_view(header_source_).substr(v.begin, v.end - v.begin);
    }

    LoadedArray read_array(const ZipMember& m, const ArraySpec& spec) {
        ZipArchive::Reader in(file_, m);
        const NpyHeader h = NpyHeaderParser::read(in, where_, m.name);
        if (h.descr != spec.dtype || h.fortran)
            throw ModelFileError(where_ + ": member '" + m.name + "' has dtype " + h.descr +
                                 " (fortran=" + (h.fortran ? "True" : "False") +
                                 "); expected C-ordered " + spec.dtype);
        if (spec.big || h.shape != spec.shape)
            throw ModelFileError(where_ + ": member '" + m.name + "' has shape " +
                                 show_shape(h.shape) + ", the header says " +
                                 (spec.big ? std::string("a dimension beyond 2^63")
                                           : show_shape(spec.shape)));
        const std::uint64_t itemsize = spec.dtype == "|b1" ? 1 : 8;
        const std::uint64_t held = in.remaining();
        const std::uint64_t nbytes = data_bytes(h.shape, itemsize, m, held);
        check_held(m, nbytes, held);
        const std::string what = "array '" + spec.name + "' of " + where_;
        check_memory(nbytes, what);
        const std::uint64_t count = nbytes / itemsize;
        check_memory(count * 8, what + " (as float64)");

        LoadedArray out;
        out.shape = h.shape;
        out.values.resize(static_cast<std::size_t>(count));
        Sha256 sha;
        // read in slices straight into the array (float64) or through a small
        // buffer (int64, bool): never a second copy of the whole member
        constexpr std::size_t chunk = std::size_t(1) << 20;
        std::vector<unsigned char> buf;
        const bool swap = !little_endian();
        std::uint64_t done = 0;  // elements
        while (done < count) {
            const std::size_t n = static_cast<std::size_t>(
                std::min<std::uint64_t>(count - done, chunk / itemsize));
            unsigned char* raw;
            if (spec.dtype == "<f8" && !swap) {
                raw = reinterpret_cast<unsigned char*>(out.values.data() + done);
            } else {
                buf.resize(n * itemsize);
                raw = buf.data();
            }
            in.read(raw, n * itemsize);
            sha.update(raw, n * itemsize);
            if (raw == buf.data()) convert(spec.dtype, raw, n, out.values.data() + done);
            done += n;
        }
        if (sha.hexdigest() != spec.sha256)
            throw ModelFileError(where_ + ": array '" + spec.name +
                                 "' does not match its checksum (corrupt)");
        return out;
    }

    static void convert(const std::string& dtype, const unsigned char* raw, std::size_t n,
                        double* out) {
        for (std::size_t i = 0; i < n; ++i) {
            const unsigned char* p = raw + i * (dtype == "|b1" ? 1 : 8);
            if (dtype == "|b1") {
                out[i] = p[0] != 0 ? 1.0 : 0.0;
            } else {
                const std::uint64_t bits = le64(p);
                if (dtype == "<f8") {
                    std::memcpy(out + i, &bits, 8);
                } else {
                    std::int64_t v;
                    std::memcpy(&v, &bits, 8);
                    out[i] = static_cast<double>(v);
                }
            }
        }
    }

    // ------------------------------------------------------------ the class's checks
    LoadedArray* array(const std::string& name) {
        const auto found = arrays_.find(name);
        return found == arrays_.end() ? nullptr : &found->second;
    }
    LoadedArray& need(const std::string& name) {
        LoadedArray* a = array(name);
        if (!a) inconsistent("KeyError: '" + name + "'");
        return *a;
    }
    [[noreturn]] void inconsistent(const std::string& why) const {
        throw ModelFileError(where_ + " holds an inconsistent " + class_name_ + " (" + why + ")");
    }
    // the model's metadata as JSON text ("{}" without any), refused unless an object
    std::string metadata_of(const Json& state) const {
        const Json* meta = state.find("metadata");
        if (!meta) return "{}";
        if (meta->type != Json::Type::Object)
            throw ModelFileError(where_ + ": metadata must be a JSON object, got " +
                                 std::string(text_at(*meta)));
        return std::string(text_at(*meta));
    }
    // the state's "names": a list of strings or null (the file's form; check_names then
    // checks them against the model)
    const Json& names_item(const Json& state) const {
        const Json& names = state_item(state, "names");
        if (names.type != Json::Type::Null) {
            bool ok = names.type == Json::Type::Array;
            for (const Json& n : names.array) ok = ok && n.type == Json::Type::String;
            if (!ok)
                throw ModelFileError(where_ + ": component names must be a list of strings or "
                                     "null");
        }
        return names;
    }
    // the checks psom.load makes on every model class's names and domain
    void check_names(const Json& names, std::size_t d) const {
        if (names.type != Json::Type::Array) return;
        if (names.array.size() != d)
            inconsistent("NameMismatchError: got " + std::to_string(names.array.size()) +
                         " names for " + std::to_string(d) + " components; expected " +
                         std::to_string(d));
        for (std::size_t i = 0; i < d; ++i)
            for (std::size_t j = 0; j < i; ++j)
                if (names.array[i].string == names.array[j].string)
                    inconsistent("NameMismatchError: names must be unique; repeated: '" +
                                 names.array[i].string + "'");
    }
    void check_domain(const std::vector<std::uint64_t>& shape, const double* lo_hi,
                      std::size_t m) const {
        if (shape != std::vector<std::uint64_t>{m, 2})
            inconsistent("ShapeError: domain must have shape (" + std::to_string(m) +
                         ", 2), one (lo, hi) per axis, got shape " + show_shape(shape));
        for (std::size_t v = 0; v < m; ++v) {
            const double span = lo_hi[2 * v + 1] - lo_hi[2 * v];
            if (!std::isfinite(span) || !(span > 0))
                inconsistent("ShapeError: domain must hold finite (lo, hi) pairs with lo < hi and "
                             "a finite span (axis " + std::to_string(v) + ")");
        }
    }
    const Json& state_item(const Json& state, const char* key) const {
        const Json* v = state.find(key);
        if (!v) inconsistent(std::string("KeyError: '") + key + "'");
        return *v;
    }
    std::size_t non_negative(const Json& v, const std::string& what) const {
        if (!v.is_int() || v.big || v.integer < 0)
            throw ModelFileError(where_ + ": " + what + " must be a non-negative integer, got " +
                                 std::string(text_at(v)));
        return static_cast<std::size_t>(v.integer);
    }

    Model build(const Json& header) {
        const Json& state = *header.find("state");
        if (class_name_ == "KernelPSOM") return build_kernel(state);
        Model model;
        model.class_name = class_name_;
        model.format_version = version_;
        // version 1 -> 2: the domain is the node box of the consecutive node axes
        std::vector<double> v1_domain;
        if (version_ == 1) {
            for (std::size_t v = 0;; ++v) {
                const LoadedArray* axis = array("node" + std::to_string(v));
                if (!axis) break;
                if (axis->shape.size() != 1 || axis->values.empty())
                    inconsistent("IndexError: node axis " + std::to_string(v) +
                                 " of a version 1 file is not a non-empty 1-D array");
                v1_domain.push_back(axis->values.front());
                v1_domain.push_back(axis->values.back());
            }
        }
        const std::size_t m = non_negative(state_item(state, "m"), "m");
        const std::size_t d = non_negative(state_item(state, "d"), "d");
        LoadedArray& W = need("weights");
        if (W.shape.size() != m + 1 || W.shape.back() != d)
            throw ModelFileError(where_ + ": weights of shape " + show_shape(W.shape) +
                                 " do not match m = " + std::to_string(m) +
                                 ", d = " + std::to_string(d));
        const Json& names = names_item(state);
        std::vector<const LoadedArray*> axes;
        for (std::size_t v = 0; v < m; ++v) axes.push_back(&need("node" + std::to_string(v)));
        const std::vector<double>* domain = nullptr;
        std::vector<std::uint64_t> domain_shape;
        if (version_ == 1) {
            domain = &v1_domain;
            domain_shape = {v1_domain.size() / 2, 2};
        } else {
            const LoadedArray& D = need("domain");
            domain = &D.values;
            domain_shape = D.shape;
        }
        // PSOM.__init__
        if (m < 1 || d < 1)
            inconsistent("ShapeError: weights must have shape (n_1, ..., n_m, d) with m >= 1 and "
                         "d >= 1, got shape " + show_shape(W.shape));
        if (m > 32)
            inconsistent("ShapeError: weights have " + std::to_string(m) +
                         " lattice axes; a PSOM has at most 32");
        check_memory(8 * W.values.size(), "the reference vectors (weights)");
        for (std::size_t v = 0; v < m; ++v) {
            const LoadedArray& a = *axes[v];
            const std::string name = "node axis " + std::to_string(v);
            if (a.shape.size() != 1)
                inconsistent("NodeSetError: " + name + " must be a 1-D array of node positions, "
                             "got shape " + show_shape(a.shape));
            if (a.values.size() < 2)
                inconsistent("NodeSetError: " + name + " needs at least 2 nodes, got " +
                             std::to_string(a.values.size()));
            for (double x : a.values)
                if (!std::isfinite(x)) inconsistent("NodeSetError: " + name + " holds NaN or infinity");
            for (std::size_t i = 0; i + 1 < a.values.size(); ++i)
                if (!(a.values[i + 1] - a.values[i] > 0))
                    inconsistent("NodeSetError: " + name + " must be strictly increasing; nodes " +
                                 std::to_string(i) + " and " + std::to_string(i + 1) +
                                 " are repeated or decreasing");
            if (!std::isfinite(a.values.back() - a.values.front()))
                inconsistent("NodeSetError: " + name + " has a span that overflows");
            if (a.values.size() != W.shape[v])
                inconsistent("NodeSetError: " + name + " has " + std::to_string(a.values.size()) +
                             " nodes but the weights have " + std::to_string(W.shape[v]) +
                             " along that axis");
        }
        check_names(names, d);
        check_domain(domain_shape, domain->data(), m);
        for (double w : W.values)
            if (!std::isfinite(w))
                inconsistent("NonFiniteError: weights hold NaN or infinity; every reference "
                             "vector must be finite");
        model.metadata_json = metadata_of(state);

        model.m = m;
        model.d = d;
        for (std::size_t v = 0; v < m; ++v) model.shape.push_back(W.shape[v]);
        model.weights = std::move(W.values);  // not a second copy of the largest array
        for (const LoadedArray* a : axes) model.nodes.push_back(a->values);
        model.domain = *domain;
        for (const Json& n : names.array) model.names.push_back(n.string);
        model.parameter_components = find_parameter_components(model);
        if (class_name_ == "LocalPSOM") local_checks(state, model);
        return model;
    }

    // psom._kernel._from_state and KernelPSOM.__init__: the same checks, then the kernel
    // system solved again from the samples (nothing derived is stored in the file)
    Model build_kernel(const Json& state) {
        Model model;
        model.class_name = class_name_;
        model.format_version = version_;
        const Json& family = state_item(state, "family");
        static const char* families[] = {"gaussian", "matern32", "matern52", "cubic", "thin_plate"};
        int code = -1;
        if (family.type == Json::Type::String)
            for (int f = 0; f < 5; ++f)
                if (family.string == families[f]) code = f;
        if (code < 0)
            throw ModelFileError(where_ + ": unknown kernel family " + std::string(text_at(family)) +
                                 "; known: ['cubic', 'gaussian', 'matern32', 'matern52', "
                                 "'thin_plate']");
        const Json& degree = state_item(state, "degree");
        // (a real 0.0 or 1.0 is the same degree to Python's `degree in (0, 1)`)
        const bool int_degree = degree.is_int() && !degree.big &&
                                (degree.integer == 0 || degree.integer == 1);
        const bool real_degree = degree.type == Json::Type::Real &&
                                 (degree.real == 0.0 || degree.real == 1.0);
        if (!int_degree && !real_degree)
            throw ModelFileError(where_ + ": kernel degree must be 0 or 1, got " +
                                 std::string(text_at(degree)));
        const Json& noise = state_item(state, "noise");
        if (!noise.is_int() && noise.type != Json::Type::Real)
            throw ModelFileError(where_ + ": kernel noise must be a number, got " +
                                 std::string(text_at(noise)));
        const double nugget = noise.type == Json::Type::Real ? noise.real
                                                              : static_cast<double>(noise.integer);
        const Json& names = names_item(state);
        LoadedArray& S = need("centres");
        LoadedArray& X = need("samples");
        const std::size_t m = non_negative(state_item(state, "m"), "m");
        const std::size_t d = non_negative(state_item(state, "d"), "d");
        if (S.shape.size() != 2 || S.shape[1] != m || X.shape.size() != 2 || X.shape[1] != d)
            throw ModelFileError(where_ + ": centres " + show_shape(S.shape) + " / samples " +
                                 show_shape(X.shape) + " do not match m = " + std::to_string(m) +
                                 ", d = " + std::to_string(d));
        const LoadedArray& scales = need("scales");
        const LoadedArray& D = need("domain");
        const LoadedArray* unit = array("unit_inverse_scales");
        const std::size_t N = static_cast<std::size_t>(S.shape[0]);
        // KernelPSOM.__init__
        if (N < 2 || m < 1)
            inconsistent("ShapeError: S must have shape (N, m) with N >= 2 and m >= 1, got " +
                         show_shape(S.shape));
        if (m > 32)
            inconsistent("ShapeError: S has " + std::to_string(m) + " axes; a PSOM has at most 32");
        if (X.shape[0] != N || d < 1)
            inconsistent("ShapeError: X must have shape (" + std::to_string(N) +
                         ", d) with d >= 1, one row per sample, got " + show_shape(X.shape));
        for (double x : S.values)
            if (!std::isfinite(x)) inconsistent("NonFiniteError: S and X must be finite");
        for (double x : X.values)
            if (!std::isfinite(x)) inconsistent("NonFiniteError: S and X must be finite");
        const std::uint64_t side = static_cast<std::uint64_t>(N + m + 1);
        check_memory(8 * side * side * 3, "the kernel matrix and its inverse");
        std::vector<double> lo(m), hi(m);
        for (std::size_t v = 0; v < m; ++v) {
            lo[v] = hi[v] = S.values[v];
            for (std::size_t i = 1; i < N; ++i) {
                lo[v] = std::min(lo[v], S.values[i * m + v]);
                hi[v] = std::max(hi[v], S.values[i * m + v]);
            }
            if (!(hi[v] > lo[v]))
                inconsistent("ShapeError: S: axis " + std::to_string(v) +
                             " has a single value; the samples must spread over every axis");
        }
        {  // distinct locations (np.unique over the rows)
            std::vector<std::size_t> order(N);
            for (std::size_t i = 0; i < N; ++i) order[i] = i;
            auto row = [&](std::size_t i) { return S.values.data() + i * m; };
            std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
                return std::lexicographical_compare(row(a), row(a) + m, row(b), row(b) + m);
            });
            for (std::size_t i = 1; i < N; ++i)
                if (std::equal(row(order[i - 1]), row(order[i - 1]) + m, row(order[i])))
                    inconsistent("ShapeError: S holds repeated parameter locations");
        }
        if (!std::isfinite(nugget) || nugget < 0)
            inconsistent("OptionError: noise must be a finite number >= 0, got " +
                         std::string(text_at(noise)));
        check_names(names, d);
        check_domain(D.shape, D.values.data(), m);
        for (std::size_t j = 0; j < d; ++j) {  // the default metric must be representable
            double a = X.values[j], b = X.values[j];
            for (std::size_t i = 1; i < N; ++i) {
                a = std::min(a, X.values[i * d + j]);
                b = std::max(b, X.values[i * d + j]);
            }
            const double span = b - a;
            if (span > 0 && !(std::isfinite(1.0 / (span * span)) && 1.0 / (span * span) > 0))
                inconsistent("NonFiniteError: weights: component " + std::to_string(j) +
                             " spans beyond what the default metric 1 / span^2 represents");
        }
        // parameter components: the first column equal to an axis' coordinates, exactly
        std::vector<std::ptrdiff_t> parameter(m, -1);
        std::vector<index_t> axis_of(d, -1);
        for (std::size_t v = 0; v < m; ++v)
            for (std::size_t k = 0; k < d && parameter[v] < 0; ++k) {
                bool equal = true;
                for (std::size_t i = 0; i < N && equal; ++i)
                    equal = X.values[i * d + k] == S.values[i * m + v];
                if (equal) parameter[v] = static_cast<std::ptrdiff_t>(k);
            }
        for (std::size_t v = 0; v < m; ++v)
            if (parameter[v] >= 0) axis_of[static_cast<std::size_t>(parameter[v])] = static_cast<index_t>(v);
        std::vector<std::size_t> fitted;
        for (std::size_t k = 0; k < d; ++k)
            if (axis_of[k] < 0) fitted.push_back(k);
        if (fitted.empty())
            inconsistent("ShapeError: X holds only parameter components; there is nothing to fit");
        if (!(scales.shape.empty() || (scales.shape.size() == 1 &&
                                       (scales.shape[0] == 1 || scales.shape[0] == m))))
            inconsistent("ValueError: scales of shape " + show_shape(scales.shape) +
                         " do not broadcast to (" + std::to_string(m) + ",)");
        std::vector<double> given(m);
        for (std::size_t v = 0; v < m; ++v) {
            given[v] = scales.values[scales.values.size() == 1 ? 0 : v];
            if (!std::isfinite(given[v]) || !(given[v] > 0))
                inconsistent("OptionError: scales must be finite and > 0");
        }
        std::vector<double> inv_l(m);  // inverse length scales in unit-box widths
        if (unit != nullptr) {
            if (unit->shape != std::vector<std::uint64_t>{m})
                inconsistent("OptionError: unit inverse scales must be " + std::to_string(m) +
                             " finite values > 0");
            for (std::size_t v = 0; v < m; ++v) {
                // psom._kernel: 1 / (1 / x) must stay finite and positive too
                const double x = unit->values[v];
                if (!(x > 0) || !std::isfinite(x) || !std::isfinite(1.0 / x) || !(1.0 / x > 0))
                    inconsistent("OptionError: unit inverse scales must be " +
                                 std::to_string(m) + " finite values > 0");
                inv_l[v] = x;
            }
        } else {
            for (std::size_t v = 0; v < m; ++v) inv_l[v] = 1.0 / (given[v] / (hi[v] - lo[v]));
        }
        // the unit-box samples and the fitted columns
        std::vector<double> U(N * m), Y(N * fitted.size());
        for (std::size_t i = 0; i < N; ++i) {
            for (std::size_t v = 0; v < m; ++v)
                U[i * m + v] = (S.values[i * m + v] - lo[v]) / (hi[v] - lo[v]);
            for (std::size_t j = 0; j < fitted.size(); ++j) Y[i * fitted.size() + j] = X.values[i * d + fitted[j]];
        }
        const KernelFamily f = static_cast<KernelFamily>(code);
        const index_t kf = static_cast<index_t>(fitted.size()), mi = static_cast<index_t>(m);
        const int deg = int_degree ? static_cast<int>(degree.integer) : static_cast<int>(degree.real);
        if (N > kernel_selection) {
            // psom.load first scores the stored choice on its evenly spread subset of the
            // samples (KernelPSOM's max_selection), which must be solvable as well:
            // np.unique(np.linspace(0, N - 1, 600).round())
            std::vector<std::size_t> sub;
            const double step = static_cast<double>(N - 1) / static_cast<double>(kernel_selection - 1);
            for (std::size_t t = 0; t < kernel_selection; ++t) {
                const double x = t + 1 == kernel_selection ? static_cast<double>(N - 1)
                                                           : static_cast<double>(t) * step;
                const std::size_t i = static_cast<std::size_t>(std::nearbyint(x));
                if (sub.empty() || sub.back() != i) sub.push_back(i);
            }
            std::vector<double> Us, Ys;
            for (std::size_t i : sub) {
                Us.insert(Us.end(), U.begin() + static_cast<std::ptrdiff_t>(i * m),
                          U.begin() + static_cast<std::ptrdiff_t>((i + 1) * m));
                Ys.insert(Ys.end(), Y.begin() + static_cast<std::ptrdiff_t>(i * fitted.size()),
                          Y.begin() + static_cast<std::ptrdiff_t>((i + 1) * fitted.size()));
            }
            const KernelFit trial = fit_kernel(f, static_cast<index_t>(sub.size()), mi, kf,
                                               Us.data(), Ys.data(), inv_l.data(), nugget, deg);
            if (!trial.ok)
                inconsistent("PSOMError: no kernel family gives a solvable system for these "
                             "samples (" + trial.why + ")");
        }
        const KernelFit fit = fit_kernel(f, static_cast<index_t>(N), mi, kf, U.data(), Y.data(),
                                         inv_l.data(), nugget, deg);
        if (!fit.ok) inconsistent("PSOMError: " + fit.why);
        model.metadata_json = metadata_of(state);
        model.m = m;
        model.d = d;
        model.shape = {N};
        model.centres = std::move(S.values);
        model.weights = std::move(X.values);
        model.domain = D.values;
        for (const Json& n : names.array) model.names.push_back(n.string);
        model.parameter_components = parameter;
        model.family = f;
        model.noise = nugget;
        model.degree = kernel_positive_definite(f) ? deg : 1;
        for (std::size_t v = 0; v < m; ++v) model.scales.push_back((hi[v] - lo[v]) / inv_l[v]);
        model.polynomial_terms = static_cast<std::size_t>(fit.q);
        model.coefficients.assign(N * d, 0.0);
        model.polynomial.assign(static_cast<std::size_t>(fit.q) * d, 0.0);
        for (std::size_t j = 0; j < fitted.size(); ++j) {
            for (std::size_t i = 0; i < N; ++i)
                model.coefficients[i * d + fitted[j]] = fit.C[i * fitted.size() + j];
            for (std::size_t t = 0; t < static_cast<std::size_t>(fit.q); ++t)
                model.polynomial[t * d + fitted[j]] = fit.B[t * fitted.size() + j];
        }
        model.sample_lo = lo;
        model.sample_hi = hi;
        return model;
    }

    //: KernelPSOM's max_selection default (the samples its choice is scored on)
    static constexpr std::size_t kernel_selection = 600;

    // PSOM._find_parameter_components: the first component equal to the node
    // coordinate of every node, exactly
    static std::vector<std::ptrdiff_t> find_parameter_components(const Model& model) {
        std::vector<std::ptrdiff_t> found(model.m, -1);
        const std::size_t N = model.node_count();
        for (std::size_t v = 0; v < model.m; ++v) {
            std::size_t stride = 1;
            for (std::size_t u = v + 1; u < model.m; ++u) stride *= model.shape[u];
            for (std::size_t k = 0; k < model.d && found[v] < 0; ++k) {
                bool equal = true;
                for (std::size_t a = 0; a < N && equal; ++a)
                    equal = model.weights[a * model.d + k] ==
                            model.nodes[v][(a / stride) % model.shape[v]];
                if (equal) found[v] = static_cast<std::ptrdiff_t>(k);
            }
        }
        return found;
    }

    void local_checks(const Json& state, Model& model) const {
        const Json& subgrid = state_item(state, "subgrid");
        if (subgrid.type != Json::Type::Array)
            inconsistent("TypeError: subgrid must be a list of sizes, got " +
                         std::string(text_at(subgrid)));
        std::vector<std::size_t> sizes;
        for (const Json& n : subgrid.array) sizes.push_back(non_negative(n, "subgrid size"));
        const Json& selection = state_item(state, "selection");
        if (selection.type != Json::Type::String)
            throw ModelFileError(where_ + ": selection must be a string, got " +
                                 std::string(text_at(selection)));
        if (sizes.size() != 1 && sizes.size() != model.m)
            inconsistent("NodeSetError: subgrid must be an int or " + std::to_string(model.m) +
                         " ints, got " + std::string(text_at(subgrid)));
        if (sizes.size() == 1) sizes.assign(model.m, sizes[0]);
        for (std::size_t v = 0; v < model.m; ++v)
            if (sizes[v] < 2 || sizes[v] > model.shape[v])
                inconsistent("NodeSetError: subgrid size " + std::to_string(sizes[v]) +
                             " on axis " + std::to_string(v) + " must lie in [2, " +
                             std::to_string(model.shape[v]) + "]");
        std::string rule = selection.string;
        if (rule != "auto" && rule != "centred" && rule != "shift" && rule != "lower" &&
            rule != "upper")
            inconsistent("OptionError: selection must be one of 'auto', 'centred', 'shift', "
                         "'lower', 'upper', got '" + rule + "'");
        bool any_odd = false, any_even = false;
        for (std::size_t w : sizes) (w % 2 ? any_odd : any_even) = true;
        if (rule == "auto") {
            if (any_odd && any_even)
                inconsistent("NodeSetError: subgrid mixes odd and even sizes; 'auto' needs one "
                             "parity");
            rule = any_odd ? "centred" : "shift";
        } else if (rule == "shift" && any_odd) {
            inconsistent("NodeSetError: selection 'shift' needs even subgrid sizes");
        } else if (rule != "shift" && any_even) {
            inconsistent("NodeSetError: selection '" + rule + "' needs odd subgrid sizes");
        }
        model.subgrid = sizes;
        model.selection = rule;
    }

    RegularFile file_;
    std::string where_;
    LoadOptions options_;
    std::string header_source_;
    std::string class_name_;
    int version_ = 0;
    std::map<std::string, LoadedArray> arrays_;
};

}  // namespace detail

/// Load a PSOM or Local-PSOM saved by Python (psom.save / model.save).
///
/// Throws psom::ModelFileError (not a regular file, not a psom model, corrupt,
/// truncated, newer format version, inconsistent content, or a class other
/// than PSOM/LocalPSOM) or psom::ResourceError (an array above
/// options.memory_limit); the message names the file and the problem.
inline Model load_model(const std::string& path, const LoadOptions& options = {}) {
    return detail::ModelLoader(path, options).load();
}

}  // namespace psom
