// A vocabulary tree of binary words (Galvez-Lopez and Tardos' bag of binary words, DBoW2): a
// hierarchical k-majority clustering of ORB descriptors; the leaves are the words, weighted by
// their inverse document frequency over the training images. Stored as a compact binary file
// ("exo-vocabulary-v1") that loads in milliseconds; a trained one ships in data/vocabulary/.
#ifndef EXO_PIPELINE_PLACE_VOCABULARY_H_
#define EXO_PIPELINE_PLACE_VOCABULARY_H_

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"
#include "pipeline/place/features.h"

namespace exo::pipeline::place {

struct VocabularyTrainOptions {
  int branching = 10;   // k children per node. Default: 10.
  int levels = 4;       // Tree depth: up to k^L words. Default: 4 (10,000 words, as ORB-SLAM's
                        // smaller vocabularies).
  int iterations = 10;  // k-majority iterations per node. Default: 10.
  uint64_t seed = 1;    // k-means++ seeding. Default: 1 (training is deterministic).
  // Called as (nodes clustered, nodes to cluster at most); may be empty.
  std::function<void(size_t, size_t)> progress;

  Status Validate() const;
};

class Vocabulary {
 public:
  // Trains on the descriptors of a set of images (one vector per image: the IDF counts images).
  static StatusOr<Vocabulary> Train(const std::vector<std::vector<Descriptor>>& images,
                                    const VocabularyTrainOptions& options);
  // Parses a serialised vocabulary; DataLoss names what is wrong (bad magic, bad tree, checksum).
  static StatusOr<Vocabulary> Parse(std::string_view bytes);
  static StatusOr<Vocabulary> Load(const std::string& path);
  std::string Serialise() const;
  Status Save(const std::string& path) const;

  int branching() const { return branching_; }
  int levels() const { return levels_; }
  size_t word_count() const { return word_node_.size(); }
  size_t node_count() const { return nodes_.size(); }
  // A checksum of the content: payloads made with one vocabulary record it, so words from another
  // vocabulary are never mixed in.
  uint64_t id() const { return id_; }

  // The word of a descriptor, descending the tree by the nearest child.
  uint32_t Transform(const Descriptor& d) const;
  // The ancestor of a word's leaf `levels_up` levels up (0 = the leaf node), as a node index:
  // features under one such node are matched against each other (the direct index).
  uint32_t AncestorNode(uint32_t word, int levels_up) const;
  float Idf(uint32_t word) const { return idf_[word]; }

 private:
  struct Node {
    Descriptor centre{};
    uint32_t parent = 0;
    uint32_t first_child = 0;  // Children are contiguous; 0 children = a leaf (a word).
    uint32_t child_count = 0;
    uint32_t word = 0;  // When a leaf.
  };
  void Finish();  // Word table and id from nodes_ and idf_.

  int branching_ = 0;
  int levels_ = 0;
  std::vector<Node> nodes_;  // nodes_[0] = root.
  std::vector<uint32_t> word_node_;
  std::vector<float> idf_;
  uint64_t id_ = 0;
};

// The vocabulary that ships with the project: $EXO_VOCABULARY when set, else
// data/vocabulary/orb-k10l4.voc of the source tree the binary was built from.
std::string DefaultVocabularyPath();

// The words of `features` in `vocabulary`, one per feature.
std::vector<uint32_t> QuantiseFeatures(const Vocabulary& vocabulary,
                                       const std::vector<Feature>& features);

}  // namespace exo::pipeline::place

#endif  // EXO_PIPELINE_PLACE_VOCABULARY_H_
