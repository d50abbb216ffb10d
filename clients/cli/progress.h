// Progress of a long command on stderr: on a terminal one line updated in place, in a log one line
// per 10%.
#ifndef EXO_CLIENTS_CLI_PROGRESS_H_
#define EXO_CLIENTS_CLI_PROGRESS_H_

#include <cstddef>
#include <functional>
#include <ostream>
#include <string>

namespace exo::cli {

// A callback (done, total) that prints "<label>: done/total frames (P%)" to `err`.
std::function<void(size_t, size_t)> ProgressPrinter(std::ostream& err, std::string label);

}  // namespace exo::cli

#endif  // EXO_CLIENTS_CLI_PROGRESS_H_
