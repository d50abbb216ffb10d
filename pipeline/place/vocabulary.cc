#include "pipeline/place/vocabulary.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

namespace exo::pipeline::place {
namespace {

constexpr char kMagic[8] = {'E', 'X', 'O', 'V', 'O', 'C', '1', '\0'};
constexpr size_t kNodeBytes = 32 + 4 + 4;

uint64_t Fnv1a(std::string_view bytes) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

template <typename T>
void Put(std::string* out, T v) {
  const size_t at = out->size();
  out->resize(at + sizeof(T));
  std::memcpy(out->data() + at, &v, sizeof(T));  // Little-endian hosts only (x86-64, arm64).
}

template <typename T>
T Get(const char* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

// Bitwise majority of the descriptors `members` of `all`: the binary analogue of a mean.
Descriptor Majority(const std::vector<Descriptor>& all, const std::vector<uint32_t>& members) {
  int counts[256] = {};
  for (uint32_t m : members) {
    const Descriptor& d = all[m];
    for (int w = 0; w < 4; ++w) {
      uint64_t bits = d[w];
      while (bits != 0) {
        counts[w * 64 + std::countr_zero(bits)]++;
        bits &= bits - 1;
      }
    }
  }
  Descriptor centre{};
  for (int b = 0; b < 256; ++b) {
    if (2 * counts[b] > static_cast<int>(members.size())) centre[b / 64] |= 1ull << (b % 64);
  }
  return centre;
}

// k-majority clustering of `members` (k-means++ seeding, Hamming distance). Returns the clusters
// that are not empty.
std::vector<std::vector<uint32_t>> Cluster(const std::vector<Descriptor>& all,
                                           const std::vector<uint32_t>& members, int k,
                                           int iterations, std::mt19937_64* rng,
                                           std::vector<Descriptor>* centres) {
  const size_t n = members.size();
  centres->clear();
  if (n <= static_cast<size_t>(k)) {
    std::vector<std::vector<uint32_t>> single;
    for (uint32_t m : members) {
      single.push_back({m});
      centres->push_back(all[m]);
    }
    return single;
  }
  // k-means++: each next centre drawn with probability proportional to the squared distance to
  // the nearest centre chosen so far.
  std::vector<double> nearest(n, std::numeric_limits<double>::max());
  centres->push_back(all[members[std::uniform_int_distribution<size_t>(0, n - 1)(*rng)]]);
  while (centres->size() < static_cast<size_t>(k)) {
    double total = 0.0;
    for (size_t i = 0; i < n; ++i) {
      const double d = HammingDistance(all[members[i]], centres->back());
      nearest[i] = std::min(nearest[i], d * d);
      total += nearest[i];
    }
    if (total <= 0.0) break;  // Fewer distinct descriptors than k.
    double pick = std::uniform_real_distribution<double>(0.0, total)(*rng);
    size_t chosen = n - 1;
    for (size_t i = 0; i < n; ++i) {
      pick -= nearest[i];
      if (pick <= 0.0) {
        chosen = i;
        break;
      }
    }
    centres->push_back(all[members[chosen]]);
  }
  const size_t kc = centres->size();
  std::vector<uint32_t> assignment(n, 0);
  std::vector<std::vector<uint32_t>> clusters(kc);
  for (int it = 0; it < iterations; ++it) {
    bool changed = it == 0;
    for (size_t i = 0; i < n; ++i) {
      int best = std::numeric_limits<int>::max();
      uint32_t best_c = 0;
      for (size_t c = 0; c < kc; ++c) {
        const int d = HammingDistance(all[members[i]], (*centres)[c]);
        if (d < best) {
          best = d;
          best_c = static_cast<uint32_t>(c);
        }
      }
      if (assignment[i] != best_c) changed = true;
      assignment[i] = best_c;
    }
    for (auto& c : clusters) c.clear();
    for (size_t i = 0; i < n; ++i) clusters[assignment[i]].push_back(members[i]);
    if (!changed) break;
    for (size_t c = 0; c < kc; ++c) {
      if (!clusters[c].empty()) (*centres)[c] = Majority(all, clusters[c]);
    }
  }
  std::vector<std::vector<uint32_t>> kept;
  std::vector<Descriptor> kept_centres;
  for (size_t c = 0; c < kc; ++c) {
    if (clusters[c].empty()) continue;
    kept.push_back(std::move(clusters[c]));
    kept_centres.push_back((*centres)[c]);
  }
  *centres = std::move(kept_centres);
  return kept;
}

}  // namespace

Status VocabularyTrainOptions::Validate() const {
  if (branching < 2 || branching > 64) {
    return InvalidArgumentError("vocabulary: branching must be in 2..64");
  }
  if (levels < 1 || levels > 8) return InvalidArgumentError("vocabulary: levels must be in 1..8");
  if (std::pow(static_cast<double>(branching), levels) > 2e7) {
    return InvalidArgumentError("vocabulary: branching^levels must be at most 20 million words");
  }
  if (iterations < 1 || iterations > 100) {
    return InvalidArgumentError("vocabulary: iterations must be in 1..100");
  }
  return Status::Ok();
}

StatusOr<Vocabulary> Vocabulary::Train(const std::vector<std::vector<Descriptor>>& images,
                                       const VocabularyTrainOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  std::vector<Descriptor> all;
  for (const auto& image : images) all.insert(all.end(), image.begin(), image.end());
  if (all.size() < static_cast<size_t>(options.branching)) {
    return InvalidArgumentError("vocabulary: " + std::to_string(all.size()) +
                                " descriptors are too few to train on (need at least " +
                                std::to_string(options.branching) + ")");
  }
  if (all.size() > std::numeric_limits<uint32_t>::max()) {
    return InvalidArgumentError("vocabulary: more than 2^32 descriptors");
  }
  Vocabulary vocabulary;
  vocabulary.branching_ = options.branching;
  vocabulary.levels_ = options.levels;
  vocabulary.nodes_.emplace_back();  // Root.

  struct Pending {
    uint32_t node;
    int depth;
    std::vector<uint32_t> members;
  };
  std::deque<Pending> queue;
  std::vector<uint32_t> everything(all.size());
  for (uint32_t i = 0; i < everything.size(); ++i) everything[i] = i;
  queue.push_back({0, 0, std::move(everything)});
  std::mt19937_64 rng(options.seed);
  size_t clustered = 0;
  size_t expected = 0;
  for (int l = 0, width = 1; l < options.levels; ++l, width *= options.branching) {
    expected += static_cast<size_t>(width);
  }
  std::vector<Descriptor> centres;
  while (!queue.empty()) {
    Pending p = std::move(queue.front());
    queue.pop_front();
    std::vector<std::vector<uint32_t>> clusters =
        Cluster(all, p.members, options.branching, options.iterations, &rng, &centres);
    const uint32_t first = static_cast<uint32_t>(vocabulary.nodes_.size());
    vocabulary.nodes_[p.node].first_child = first;
    vocabulary.nodes_[p.node].child_count = static_cast<uint32_t>(clusters.size());
    for (size_t c = 0; c < clusters.size(); ++c) {
      Node child;
      child.centre = centres[c];
      child.parent = p.node;
      vocabulary.nodes_.push_back(child);
      if (p.depth + 1 < options.levels && clusters[c].size() > 1) {
        queue.push_back({first + static_cast<uint32_t>(c), p.depth + 1, std::move(clusters[c])});
      }
    }
    if (options.progress) options.progress(++clustered, expected);
  }
  vocabulary.Finish();

  // Inverse document frequency: log(images / images containing the word).
  std::vector<uint32_t> containing(vocabulary.word_count(), 0);
  std::vector<uint32_t> last_image(vocabulary.word_count(), std::numeric_limits<uint32_t>::max());
  for (uint32_t i = 0; i < images.size(); ++i) {
    for (const Descriptor& d : images[i]) {
      const uint32_t w = vocabulary.Transform(d);
      if (last_image[w] != i) {
        last_image[w] = i;
        containing[w]++;
      }
    }
  }
  const double n_images = static_cast<double>(std::max<size_t>(images.size(), 1));
  vocabulary.idf_.resize(vocabulary.word_count());
  for (size_t w = 0; w < containing.size(); ++w) {
    vocabulary.idf_[w] =
        static_cast<float>(std::log(n_images / std::max<uint32_t>(containing[w], 1)));
  }
  vocabulary.Finish();
  return vocabulary;
}

void Vocabulary::Finish() {
  word_node_.clear();
  for (uint32_t i = 0; i < nodes_.size(); ++i) {
    if (nodes_[i].child_count == 0) {
      nodes_[i].word = static_cast<uint32_t>(word_node_.size());
      word_node_.push_back(i);
    }
  }
  if (idf_.size() != word_node_.size()) idf_.assign(word_node_.size(), 1.0f);
  id_ = Fnv1a(Serialise());
}

uint32_t Vocabulary::Transform(const Descriptor& d) const {
  uint32_t node = 0;
  while (nodes_[node].child_count > 0) {
    const Node& n = nodes_[node];
    int best = std::numeric_limits<int>::max();
    uint32_t best_child = n.first_child;
    for (uint32_t c = n.first_child; c < n.first_child + n.child_count; ++c) {
      const int dist = HammingDistance(d, nodes_[c].centre);
      if (dist < best) {
        best = dist;
        best_child = c;
      }
    }
    node = best_child;
  }
  return nodes_[node].word;
}

uint32_t Vocabulary::AncestorNode(uint32_t word, int levels_up) const {
  uint32_t node = word_node_[word];
  for (int l = 0; l < levels_up && node != 0; ++l) node = nodes_[node].parent;
  return node;
}

std::string Vocabulary::Serialise() const {
  std::string out(kMagic, sizeof(kMagic));
  Put<uint32_t>(&out, static_cast<uint32_t>(branching_));
  Put<uint32_t>(&out, static_cast<uint32_t>(levels_));
  Put<uint32_t>(&out, static_cast<uint32_t>(nodes_.size()));
  for (const Node& n : nodes_) {
    const size_t at = out.size();
    out.resize(at + 32);
    std::memcpy(out.data() + at, n.centre.data(), 32);
    Put<uint32_t>(&out, n.first_child);
    Put<uint32_t>(&out, n.child_count);
  }
  for (float idf : idf_) Put<float>(&out, idf);
  Put<uint64_t>(&out, Fnv1a(out));
  return out;
}

StatusOr<Vocabulary> Vocabulary::Parse(std::string_view bytes) {
  constexpr size_t kHeader = sizeof(kMagic) + 12;
  if (bytes.size() < kHeader + 8 || std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0) {
    return DataLossError("vocabulary: not an exo-vocabulary-v1 file");
  }
  if (Fnv1a(bytes.substr(0, bytes.size() - 8)) != Get<uint64_t>(bytes.data() + bytes.size() - 8)) {
    return DataLossError("vocabulary: checksum mismatch (file damaged or truncated)");
  }
  Vocabulary v;
  v.branching_ = static_cast<int>(Get<uint32_t>(bytes.data() + 8));
  v.levels_ = static_cast<int>(Get<uint32_t>(bytes.data() + 12));
  const uint32_t node_count = Get<uint32_t>(bytes.data() + 16);
  if (v.branching_ < 2 || v.branching_ > 64 || v.levels_ < 1 || v.levels_ > 8 || node_count < 2 ||
      (bytes.size() - kHeader - 8) / kNodeBytes < node_count) {
    return DataLossError("vocabulary: bad header (branching, levels or node count)");
  }
  v.nodes_.resize(node_count);
  const char* p = bytes.data() + kHeader;
  std::vector<uint8_t> has_parent(node_count, 0);
  size_t leaves = 0;
  for (uint32_t i = 0; i < node_count; ++i, p += kNodeBytes) {
    Node& n = v.nodes_[i];
    std::memcpy(n.centre.data(), p, 32);
    n.first_child = Get<uint32_t>(p + 32);
    n.child_count = Get<uint32_t>(p + 36);
    if (n.child_count == 0) {
      ++leaves;
      continue;
    }
    // Children come after their parent, inside the table, and each node has one parent: a tree.
    if (n.child_count > static_cast<uint32_t>(v.branching_) || n.first_child <= i ||
        n.first_child > node_count || node_count - n.first_child < n.child_count) {
      return DataLossError("vocabulary: node " + std::to_string(i) + " has bad children");
    }
    for (uint32_t c = n.first_child; c < n.first_child + n.child_count; ++c) {
      if (has_parent[c]++)
        return DataLossError("vocabulary: node " + std::to_string(c) + " has two parents");
      v.nodes_[c].parent = i;
    }
  }
  for (uint32_t i = 1; i < node_count; ++i) {
    if (!has_parent[i])
      return DataLossError("vocabulary: node " + std::to_string(i) + " is not in the tree");
  }
  if (v.nodes_[0].child_count == 0) return DataLossError("vocabulary: the root has no children");
  if (bytes.size() != kHeader + node_count * kNodeBytes + leaves * 4 + 8) {
    return DataLossError("vocabulary: size does not match " + std::to_string(leaves) + " words");
  }
  v.idf_.resize(leaves);
  for (size_t w = 0; w < leaves; ++w, p += 4) {
    v.idf_[w] = Get<float>(p);
    if (!std::isfinite(v.idf_[w]) || v.idf_[w] < 0.0f) {
      return DataLossError("vocabulary: word " + std::to_string(w) + " has a bad weight");
    }
  }
  v.Finish();
  return v;
}

StatusOr<Vocabulary> Vocabulary::Load(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError("vocabulary: cannot open " + path);
  std::ostringstream buffer;
  buffer << in.rdbuf();
  StatusOr<Vocabulary> v = Parse(buffer.str());
  if (!v.ok()) return Status(v.status().code(), path + ": " + v.status().message());
  return v;
}

Status Vocabulary::Save(const std::string& path) const {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return InvalidArgumentError("vocabulary: cannot write " + tmp);
    const std::string bytes = Serialise();
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out.flush()) return InternalError("vocabulary: writing " + tmp + " failed");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    return InternalError("vocabulary: cannot rename " + tmp + " to " + path);
  }
  return Status::Ok();
}

std::string DefaultVocabularyPath() {
  const char* env = std::getenv("EXO_VOCABULARY");
  return env != nullptr && env[0] != '\0' ? std::string(env) : std::string(EXO_DEFAULT_VOCABULARY);
}

std::vector<uint32_t> QuantiseFeatures(const Vocabulary& vocabulary,
                                       const std::vector<Feature>& features) {
  std::vector<uint32_t> words(features.size());
  // In blocks of 256 features, on the free cores (a frame's 1,000 take ~0.7 ms on one).
  tbb::parallel_for(tbb::blocked_range<size_t>(0, features.size(), 256),
                    [&](const tbb::blocked_range<size_t>& range) {
                      for (size_t i = range.begin(); i != range.end(); ++i) {
                        words[i] = vocabulary.Transform(features[i].descriptor);
                      }
                    });
  return words;
}

}  // namespace exo::pipeline::place
