#include "clients/cli/progress.h"

#include <unistd.h>

namespace exo::cli {

std::function<void(size_t, size_t)> ProgressPrinter(std::ostream& err, std::string label) {
  const bool tty = ::isatty(STDERR_FILENO) != 0;
  return
      [&err, tty, label = std::move(label), last = size_t{0}](size_t done, size_t total) mutable {
        const size_t percent = total == 0 ? 100 : done * 100 / total;
        if (percent / 10 != last / 10 || done == total) {
          err << (tty ? "\r" : "") << label << ": " << done << "/" << total << " frames ("
              << percent << "%)" << (done == total || !tty ? "\n" : "") << std::flush;
          last = percent;
        }
      };
}

}  // namespace exo::cli
