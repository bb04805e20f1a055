// A minimal, strict reader of stored (uncompressed) zip archives: what numpy's
// savez writes and psom.save uses. No third-party code.
//
// It mirrors psom.persistence's checks, so that whatever Python refuses is
// refused here too: the file must be a regular file holding exactly one zip
// archive (nothing before, between or after the members, no archive comment,
// one disk), members stored, not encrypted, without data descriptors; sizes
// are checked against the file before anything is allocated, and each
// member's CRC-32 is verified as it is read.
#pragma once

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "../errors.hpp"
#include "checksum.hpp"

#if defined(_WIN32)
#include <sys/stat.h>
#include <sys/types.h>
#else
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#endif

namespace psom::detail {

inline std::uint16_t le16(const unsigned char* p) {
    return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
inline std::uint32_t le32(const unsigned char* p) {
    return std::uint32_t(p[0]) | (std::uint32_t(p[1]) << 8) | (std::uint32_t(p[2]) << 16) |
           (std::uint32_t(p[3]) << 24);
}
inline std::uint64_t le64(const unsigned char* p) {
    return std::uint64_t(le32(p)) | (std::uint64_t(le32(p + 4)) << 32);
}

/// A read-only regular file, read by offset. Refuses directories, FIFOs,
/// devices and sockets; the type is checked on the open descriptor, so the
/// file cannot be swapped between the check and the read.
class RegularFile {
public:
    explicit RegularFile(const std::string& path) : where_(path) {
#if defined(_WIN32)
        fp_ = std::fopen(path.c_str(), "rb");
        if (!fp_) fail_open(errno);
        struct _stat64 st;
        if (_fstat64(_fileno(fp_), &st) != 0) fail_open(errno);
        if ((st.st_mode & _S_IFMT) != _S_IFREG) not_regular(st.st_mode & _S_IFMT);
        size_ = static_cast<std::uint64_t>(st.st_size);
#else
        // O_NONBLOCK: opening a FIFO must not wait for a writer.
        fd_ = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
        if (fd_ < 0) fail_open(errno);
        struct stat st;
        if (::fstat(fd_, &st) != 0) fail_open(errno);
        if (!S_ISREG(st.st_mode)) not_regular(st.st_mode);
        const int flags = ::fcntl(fd_, F_GETFL);
        if (flags >= 0) ::fcntl(fd_, F_SETFL, flags & ~O_NONBLOCK);
        size_ = static_cast<std::uint64_t>(st.st_size);
#endif
    }
    RegularFile(const RegularFile&) = delete;
    RegularFile& operator=(const RegularFile&) = delete;
    ~RegularFile() { close(); }

    std::uint64_t size() const { return size_; }
    const std::string& where() const { return where_; }

    /// Read exactly n bytes at offset; a short read means the file shrank or is
    /// damaged, reported as truncation.
    void read_at(std::uint64_t offset, void* buf, std::size_t n) const {
        auto* out = static_cast<unsigned char*>(buf);
#if defined(_WIN32)
        if (_fseeki64(fp_, static_cast<long long>(offset), SEEK_SET) != 0 ||
            std::fread(out, 1, n, fp_) != n)
            throw ModelFileError(where_ + " is truncated or unreadable (read of " +
                                 std::to_string(n) + " bytes at " + std::to_string(offset) + ")");
#else
        while (n > 0) {
            const ssize_t got = ::pread(fd_, out, n, static_cast<off_t>(offset));
            if (got < 0 && errno == EINTR) continue;
            if (got <= 0)
                throw ModelFileError(where_ + " is truncated or unreadable (read at byte " +
                                     std::to_string(offset) + ": " +
                                     (got < 0 ? std::strerror(errno) : "end of file") + ")");
            out += got;
            n -= static_cast<std::size_t>(got);
            offset += static_cast<std::uint64_t>(got);
        }
#endif
    }

private:
    [[noreturn]] void fail_open(int err) {
        close();
        if (err == EISDIR)
            throw ModelFileError(where_ + " is a directory, not a model file; psom reads models "
                                 "from regular files only");
        throw ModelFileError("cannot open " + where_ + ": " + std::strerror(err) +
                             (err == ENOENT ? " (no such model file)" : ""));
    }
    [[noreturn]] void not_regular(unsigned mode) {
        close();
        const char* kind = "not a regular file";
#if !defined(_WIN32)
        if (S_ISDIR(mode)) kind = "a directory";
        else if (S_ISFIFO(mode)) kind = "a FIFO (named pipe)";
        else if (S_ISCHR(mode)) kind = "a character device";
        else if (S_ISBLK(mode)) kind = "a block device";
        else if (S_ISSOCK(mode)) kind = "a socket";
#else
        if (mode == _S_IFDIR) kind = "a directory";
        else if (mode == _S_IFCHR) kind = "a character device";
#endif
        throw ModelFileError(where_ + " is " + kind +
                             ", not a model file; psom reads models from regular files only");
    }
    void close() {
#if defined(_WIN32)
        if (fp_) std::fclose(fp_);
        fp_ = nullptr;
#else
        if (fd_ >= 0) ::close(fd_);
        fd_ = -1;
#endif
    }

    std::string where_;
    std::uint64_t size_ = 0;
#if defined(_WIN32)
    std::FILE* fp_ = nullptr;
#else
    int fd_ = -1;
#endif
};

/// One member of the archive, from the central directory (zip64 sizes resolved).
struct ZipMember {
    std::string name;
    std::uint16_t flags = 0;
    std::uint16_t method = 0;
    std::uint32_t crc = 0;
    std::uint64_t compressed = 0, size = 0;
    std::uint64_t header_offset = 0;
    std::uint64_t data_offset = 0;  ///< after the local header, name and extra field
};

class ZipArchive {
public:
    /// A psom file has a few dozen members; their directory is a few kilobytes.
    static constexpr std::uint64_t max_directory_bytes = 1u << 20;

    explicit ZipArchive(const RegularFile& file) : file_(file) {
        const std::uint64_t cd_offset = check_archive_end();
        read_directory(cd_offset);
        check_members_tile(cd_offset);
    }

    const std::vector<ZipMember>& members() const { return members_; }

    /// Reads a stored member's bytes [offset, offset + n) of its data; after the
    /// last byte of the member was read through `reader`, its CRC-32 is checked.
    class Reader {
    public:
        Reader(const RegularFile& file, const ZipMember& m) : file_(file), m_(m) {}
        std::uint64_t position() const { return pos_; }
        std::uint64_t remaining() const { return m_.size - pos_; }
        void read(void* buf, std::size_t n) {
            if (n > remaining())
                throw ModelFileError(file_.where() + ": member '" + m_.name + "' is truncated");
            file_.read_at(m_.data_offset + pos_, buf, n);
            crc_.update(static_cast<const unsigned char*>(buf), n);
            pos_ += n;
            if (pos_ == m_.size && crc_.value() != m_.crc)
                throw ModelFileError(file_.where() + " is corrupt or truncated: Bad CRC-32 for "
                                     "file '" + m_.name + "'");
        }

    private:
        const RegularFile& file_;
        const ZipMember& m_;
        Crc32 crc_;
        std::uint64_t pos_ = 0;
    };

private:
    [[noreturn]] void not_zip() const {
        throw ModelFileError(file_.where() + " is not a psom model file (not an .npz archive)");
    }

    // The end record must close the file right after the central directory:
    // nothing appended, no archive comment, one disk.
    std::uint64_t check_archive_end() {
        const std::uint64_t size = file_.size();
        if (size < 22) not_zip();
        unsigned char e[22];
        file_.read_at(size - 22, e, 22);
        if (std::memcmp(e, "PK\x05\x06", 4) != 0 || le16(e + 20) != 0) {
            unsigned char head[4] = {0, 0, 0, 0};
            file_.read_at(0, head, 4);
            if (std::memcmp(head, "PK\x03\x04", 4) == 0)
                throw ModelFileError(file_.where() +
                                     ": data follows the end of the zip archive (junk appended, "
                                     "or a truncated file); psom files end with the archive");
            not_zip();
        }
        const std::uint16_t disk = le16(e + 4), cd_disk = le16(e + 6);
        std::uint64_t entries = le16(e + 10), cd_size = le32(e + 12), cd_offset = le32(e + 16);
        std::uint64_t end = size - 22;
        if (disk != 0 || cd_disk != 0 || le16(e + 8) != le16(e + 10))
            throw ModelFileError(file_.where() + ": zip archives that span several disks are "
                                 "not psom model files");
        if (entries == 0xFFFF || cd_size == 0xFFFFFFFFu || cd_offset == 0xFFFFFFFFu) {
            // zip64: a 56-byte record and a 20-byte locator before the end record
            if (size < 22 + 20 + 56)
                throw ModelFileError(file_.where() + " is corrupt (truncated zip64 end record)");
            end = size - 22 - 20 - 56;
            unsigned char r[76];
            file_.read_at(end, r, 76);
            if (std::memcmp(r, "PK\x06\x06", 4) != 0 || std::memcmp(r + 56, "PK\x06\x07", 4) != 0 ||
                le64(r + 56 + 8) != end || le32(r + 56 + 4) != 0 || le32(r + 56 + 16) > 1 ||
                le32(r + 16) != 0 || le32(r + 20) != 0)
                throw ModelFileError(file_.where() + " is corrupt (bad zip64 end record)");
            entries = le64(r + 32);
            cd_size = le64(r + 40);
            cd_offset = le64(r + 48);
        }
        if (cd_offset > end || cd_size > end - cd_offset || cd_offset + cd_size != end ||
            cd_size > max_directory_bytes)
            throw ModelFileError(
                file_.where() + ": the zip archive does not span the file (data before it, or a "
                "damaged directory: directory at " + std::to_string(cd_offset) + " + " +
                std::to_string(cd_size) + " bytes, end record at " + std::to_string(end) + ")");
        entries_ = entries;
        cd_size_ = cd_size;
        return cd_offset;
    }

    [[noreturn]] void bad_directory(const std::string& why) const {
        throw ModelFileError(file_.where() + " is corrupt or truncated: " + why);
    }

    void read_directory(std::uint64_t cd_offset) {
        std::vector<unsigned char> cd(static_cast<std::size_t>(cd_size_));
        if (!cd.empty()) file_.read_at(cd_offset, cd.data(), cd.size());
        std::size_t p = 0;
        while (p < cd.size()) {
            if (cd.size() - p < 46) bad_directory("Truncated central directory");
            const unsigned char* c = cd.data() + p;
            if (std::memcmp(c, "PK\x01\x02", 4) != 0)
                bad_directory("Bad magic number for central directory");
            ZipMember m;
            // "version needed to extract": one byte (the next one is the host system,
            // which readers ignore)
            const unsigned version_needed = c[6];
            m.flags = le16(c + 8);
            m.method = le16(c + 10);
            m.crc = le32(c + 16);
            m.compressed = le32(c + 20);
            m.size = le32(c + 24);
            const std::size_t name_len = le16(c + 28), extra_len = le16(c + 30),
                              comment_len = le16(c + 32);
            m.header_offset = le32(c + 42);
            if (cd.size() - p - 46 < name_len + extra_len + comment_len)
                bad_directory("Truncated central directory");
            if (version_needed > 63)
                bad_directory("zip file version " + std::to_string(version_needed / 10) + "." +
                              std::to_string(version_needed % 10) + " is not supported");
            m.name.assign(reinterpret_cast<const char*>(c + 46), name_len);
            // psom writes ASCII names; other bytes would decode differently under the
            // zip's two name encodings (cp437 or, with flag 0x800, UTF-8)
            for (char byte : m.name)
                if (const auto ch = static_cast<unsigned char>(byte); ch < 0x20 || ch >= 0x7F)
                    throw ModelFileError(file_.where() + ": archive member name is not ASCII");
            decode_extra(m, c + 46 + name_len, extra_len);
            members_.push_back(std::move(m));
            p += 46 + name_len + extra_len + comment_len;
        }
        if (members_.size() != entries_)
            bad_directory("the directory holds " + std::to_string(members_.size()) +
                          " members, its end record says " + std::to_string(entries_));
    }

    // The zip64 extra field (0x0001) holds, in order, those of size, compressed
    // size and header offset whose 32-bit fields are 0xFFFFFFFF.
    void decode_extra(ZipMember& m, const unsigned char* x, std::size_t n) const {
        std::size_t p = 0;
        while (p + 4 <= n) {
            const std::uint16_t tag = le16(x + p);
            const std::size_t len = le16(x + p + 2);
            if (p + 4 + len > n) bad_directory("Corrupt extra field");
            if (tag == 0x0001) {
                std::size_t q = p + 4;
                const std::size_t stop = p + 4 + len;
                for (std::uint64_t* field : {&m.size, &m.compressed, &m.header_offset}) {
                    if (*field != 0xFFFFFFFFu) continue;
                    if (q + 8 > stop) bad_directory("Corrupt zip64 extra field");
                    *field = le64(x + q);
                    q += 8;
                }
            }
            p += 4 + len;
        }
        if (p != n) bad_directory("Corrupt extra field");
    }

    // The members must fill the file from byte 0 to the central directory, gap-free.
    void check_members_tile(std::uint64_t cd_offset) {
        std::vector<ZipMember*> order;
        for (auto& m : members_) order.push_back(&m);
        std::sort(order.begin(), order.end(), [](const ZipMember* a, const ZipMember* b) {
            return a->header_offset < b->header_offset;
        });
        std::uint64_t position = 0;
        for (ZipMember* m : order) {
            if (m->header_offset != position)
                throw ModelFileError(file_.where() + ": unexpected data at byte " +
                                     std::to_string(position) + " of the archive (member '" +
                                     m->name + "' starts at " +
                                     std::to_string(m->header_offset) + ")");
            if (cd_offset - position < 30)
                throw ModelFileError(file_.where() + " is truncated (member '" + m->name + "')");
            unsigned char h[30];
            file_.read_at(position, h, 30);
            const std::uint16_t flags = le16(h + 6);
            const std::uint64_t name_len = le16(h + 26), extra_len = le16(h + 28);
            if (std::memcmp(h, "PK\x03\x04", 4) != 0 || (flags & 0x09) || (m->flags & 0x61))
                throw ModelFileError(file_.where() + ": member '" + m->name +
                                     "' has a bad local header (or is encrypted, or uses a data "
                                     "descriptor psom never writes)");
            const std::uint64_t head = 30 + name_len + extra_len;
            if (cd_offset - position < head || cd_offset - position - head < m->compressed)
                throw ModelFileError(file_.where() + " is truncated (member '" + m->name + "')");
            std::string local(static_cast<std::size_t>(name_len), '\0');
            if (name_len) file_.read_at(position + 30, local.data(), local.size());
            if (local != m->name)
                throw ModelFileError(file_.where() + " is corrupt or truncated: File name in "
                                     "directory '" + m->name + "' and header '" + local +
                                     "' differ");
            m->data_offset = position + head;
            position += head + m->compressed;
        }
        if (position != cd_offset)
            throw ModelFileError(file_.where() + ": " + std::to_string(cd_offset - position) +
                                 " bytes of unexpected data between the last member and the "
                                 "archive's directory");
    }

    const RegularFile& file_;
    std::vector<ZipMember> members_;
    std::uint64_t entries_ = 0, cd_size_ = 0;
};

}  // namespace psom::detail
