// psom C++ API: the exception types (mirroring psom.errors in Python).
//
// Every error psom's C++ code throws derives from psom::Error (itself a
// std::runtime_error), so a control loop can catch one type; the subclasses
// say what kind of problem it was, and what() names the offending thing.
#pragma once

#include <stdexcept>
#include <string>

namespace psom {

/// Base of every psom C++ exception.
class Error : public std::runtime_error {
public:
    explicit Error(const std::string& what) : std::runtime_error(what) {}
};

/// A model file that cannot be loaded: not a regular file, not a psom model,
/// corrupt, truncated, of a newer format version, or of a class the C++ API
/// does not support (psom.errors.ModelFileError in Python).
class ModelFileError : public Error {
public:
    explicit ModelFileError(const std::string& what) : Error(what) {}
};

/// An allocation the caller's memory limit forbids (psom.errors.ResourceError).
class ResourceError : public Error {
public:
    explicit ResourceError(const std::string& what) : Error(what) {}
};

}  // namespace psom
