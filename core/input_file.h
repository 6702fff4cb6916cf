// Reading the files a user names: only regular files (a FIFO with no writer would block forever, a
// device may never end), read errors named with the file, a UTF-8 byte order mark dropped from
// text, and UTF-8 validity for text that goes into the database.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

namespace geolift {

// Fails (naming `path`) unless it is an existing regular file, or a symbolic link to one.
void RequireRegularFile(const std::filesystem::path& path);

// Fails unless `path` is a regular file or a directory (inputs that may be either: a model folder).
void RequireRegularFileOrDirectory(const std::filesystem::path& path);

// The whole of a regular text file, without a leading UTF-8 byte order mark.
std::string ReadTextFile(const std::filesystem::path& path);

// `text` without a leading UTF-8 byte order mark (EF BB BF).
std::string_view StripUtf8Bom(std::string_view text);

// True when `text` is well-formed UTF-8 (no overlong forms, surrogates or code points past
// U+10FFFF).
bool IsValidUtf8(std::string_view text);

// Fails with "WHERE: WHAT is not valid UTF-8 (byte N)" unless `text` is valid UTF-8 with no NUL.
void CheckUtf8Text(std::string_view text, std::string_view what, std::string_view where);

}  // namespace geolift
