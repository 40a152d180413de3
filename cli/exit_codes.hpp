#pragma once
// The exit codes of every vgl command (documented in `vgl --help`).
namespace vgl::cli {
inline constexpr int kExitDone = 0;        // done: the tests ran, the request is valid
inline constexpr int kExitFailed = 1;      // a test failed or was cancelled, or its results could not be written
inline constexpr int kExitBadRequest = 2;  // bad usage or a bad request: nothing was run
}  // namespace vgl::cli
