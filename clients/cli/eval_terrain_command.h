// `exosense eval terrain`, `eval traversability` and `eval rooms`: a stored map version's terrain
// and rooms against a simulated dataset's exact ground truth (paper Exp C, D and E). Dispatched by
// RunEvalCommand (commands.h).
#ifndef EXO_CLIENTS_CLI_EVAL_TERRAIN_COMMAND_H_
#define EXO_CLIENTS_CLI_EVAL_TERRAIN_COMMAND_H_

#include <iosfwd>
#include <string>
#include <vector>

namespace exo::cli {

// Arguments after the operation name. Exit codes: 0 ok, 1 bad input or evaluation failure (the
// message names the file, map or room), 2 bad flags.
int RunEvalTerrain(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);
int RunEvalTraversability(const std::vector<std::string>& args, std::ostream& out,
                          std::ostream& err);
int RunEvalRooms(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

}  // namespace exo::cli

#endif  // EXO_CLIENTS_CLI_EVAL_TERRAIN_COMMAND_H_
