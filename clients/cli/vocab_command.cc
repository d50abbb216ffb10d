// `exosense vocab`: trains the bag-of-words vocabulary (pipeline/place/vocabulary.h) from folders
// of images, and describes a vocabulary file.

#include <algorithm>
#include <cctype>
#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <ostream>
#include <sstream>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "clients/cli/progress.h"
#include "core/camera_model.h"
#include "pipeline/place/features.h"
#include "pipeline/place/vocabulary.h"

namespace exo::cli {
namespace {

namespace fs = std::filesystem;

// Colour or grey 8-bit images under `root` (recursively), sorted by path.
std::vector<fs::path> FindImages(const fs::path& root, std::error_code* error) {
  std::vector<fs::path> images;
  for (fs::recursive_directory_iterator it(root, *error), end; !*error && it != end;
       it.increment(*error)) {
    if (!it->is_regular_file()) continue;
    std::string ext = it->path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (ext == ".png" || ext == ".jpg" || ext == ".jpeg") images.push_back(it->path());
  }
  std::sort(images.begin(), images.end());
  return images;
}

int RunTrain(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  std::string images_flag, output;
  int every = 1, max_features = 500;
  bool json = false, quiet = false;
  pipeline::place::VocabularyTrainOptions options;
  FlagSet flags("vocab train",
                "Trains a vocabulary tree of ORB words (k-majority clustering, TF-IDF weights)\n"
                "from the 8-bit images (PNG, JPEG) under the given folders; 16-bit images (depth)\n"
                "are skipped. Writes the compact binary vocabulary file.");
  flags.AddString("images", &images_flag, "comma-separated image folders (searched recursively)",
                  true);
  flags.AddString("out", &output, "vocabulary file to write", true);
  flags.AddInt("every", &every, "use every n-th image of each folder");
  flags.AddInt("max-features", &max_features, "ORB features per image");
  flags.AddInt("branching", &options.branching, "children per node (k)");
  flags.AddInt("levels", &options.levels, "tree depth (L): up to k^L words");
  flags.AddInt("iterations", &options.iterations, "k-majority iterations per node");
  flags.AddBool("json", &json, "print the result as JSON");
  flags.AddBool("quiet", &quiet, "no progress on stderr");
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense vocab train: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  if (Status s = options.Validate(); !s.ok() || every < 1 || max_features < 10) {
    err << "exosense vocab train: "
        << (s.ok() ? "--every must be >= 1, --max-features >= 10" : s.message()) << "\n";
    return 2;
  }
  std::vector<fs::path> files;
  std::stringstream folders(images_flag);
  for (std::string folder; std::getline(folders, folder, ',');) {
    if (folder.empty()) continue;
    std::error_code error;
    std::vector<fs::path> found = FindImages(folder, &error);
    if (error) {
      err << "exosense vocab train: cannot read folder " << folder << ": " << error.message()
          << "\n";
      return 1;
    }
    for (size_t i = 0; i < found.size(); i += static_cast<size_t>(every)) {
      files.push_back(found[i]);
    }
  }
  const auto t0 = std::chrono::steady_clock::now();
  pipeline::place::FeatureOptions feature_options;
  feature_options.max_features = max_features;
  std::vector<std::vector<pipeline::place::Descriptor>> images;
  size_t descriptors = 0, skipped = 0;
  const auto progress =
      quiet ? std::function<void(size_t, size_t)>() : ProgressPrinter(err, "vocab train: features");
  for (size_t i = 0; i < files.size(); ++i) {
    const cv::Mat image = cv::imread(files[i].string(), cv::IMREAD_UNCHANGED);
    if (progress) progress(i + 1, files.size());
    if (image.empty() || image.depth() != CV_8U ||
        (image.channels() != 1 && image.channels() != 3)) {
      ++skipped;
      continue;
    }
    const core::CameraIntrinsics intrinsics = core::CameraIntrinsics::Pinhole(
        image.cols, image.rows, image.cols, image.cols, image.cols / 2.0, image.rows / 2.0);
    StatusOr<std::unique_ptr<core::CameraModel>> camera = core::CreateCameraModel(intrinsics);
    StatusOr<std::vector<pipeline::place::Feature>> features =
        camera.ok()
            ? pipeline::place::ExtractFeatures(image, cv::Mat(), 1e-3, **camera, feature_options)
            : StatusOr<std::vector<pipeline::place::Feature>>(camera.status());
    if (!features.ok()) {
      err << "exosense vocab train: " << files[i].string() << ": " << features.status().message()
          << "\n";
      return 1;
    }
    std::vector<pipeline::place::Descriptor> d;
    for (const auto& f : *features) d.push_back(f.descriptor);
    descriptors += d.size();
    images.push_back(std::move(d));
  }
  if (!quiet) options.progress = ProgressPrinter(err, "vocab train: clustering");
  StatusOr<pipeline::place::Vocabulary> vocabulary =
      pipeline::place::Vocabulary::Train(images, options);
  if (!vocabulary.ok()) {
    err << "exosense vocab train: " << vocabulary.status().message() << "\n";
    return 1;
  }
  if (Status s = vocabulary->Save(output); !s.ok()) {
    err << "exosense vocab train: " << s.message() << "\n";
    return 1;
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  nlohmann::json result = {{"out", output},
                           {"images", images.size()},
                           {"skipped", skipped},
                           {"descriptors", descriptors},
                           {"words", vocabulary->word_count()},
                           {"nodes", vocabulary->node_count()},
                           {"bytes", vocabulary->Serialise().size()},
                           {"seconds", seconds}};
  if (json) {
    out << result.dump(2) << "\n";
  } else {
    out << "vocabulary " << output << ": " << vocabulary->word_count() << " words from "
        << descriptors << " descriptors of " << images.size() << " images (" << skipped
        << " skipped) in " << seconds << " s\n";
  }
  return 0;
}

int RunInfo(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  std::string path;
  FlagSet flags("vocab info", "Loads a vocabulary file and prints its shape and load time.");
  flags.AddString("vocabulary", &path, "vocabulary file", true);
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense vocab info: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  const auto t0 = std::chrono::steady_clock::now();
  StatusOr<pipeline::place::Vocabulary> vocabulary = pipeline::place::Vocabulary::Load(path);
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  if (!vocabulary.ok()) {
    err << "exosense vocab info: " << vocabulary.status().message() << "\n";
    return 1;
  }
  nlohmann::json info = {{"vocabulary", path},
                         {"branching", vocabulary->branching()},
                         {"levels", vocabulary->levels()},
                         {"words", vocabulary->word_count()},
                         {"nodes", vocabulary->node_count()},
                         {"id", std::to_string(vocabulary->id())},
                         {"load_ms", ms}};
  out << info.dump(2) << "\n";
  return 0;
}

}  // namespace

int RunVocabCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  const std::string usage =
      "usage: exosense vocab train|info [flags]   (--help after the subcommand for its flags)\n";
  if (args.empty() || args[0] == "--help" || args[0] == "-h") {
    (args.empty() ? err : out) << usage;
    return args.empty() ? 2 : 0;
  }
  const std::vector<std::string> rest(args.begin() + 1, args.end());
  if (args[0] == "train") return RunTrain(rest, out, err);
  if (args[0] == "info") return RunInfo(rest, out, err);
  err << "exosense vocab: unknown subcommand '" << args[0] << "'\n" << usage;
  return 2;
}

}  // namespace exo::cli
