// Instruction tokenizer and vocabulary.
#pragma once

#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace blocks::learn {

// Lower-cases ASCII and splits punctuation off words. "The block's top." ->
// {"the", "block", "'", "s", "top", "."}. Digits stay inside tokens ("2nd").
std::vector<std::string> Tokenize(std::string_view text);

// Advice sentences: as Tokenize, but a hyphen joining words separates them ("lower-left" ->
// {"lower", "left"}); before a digit it stays a minus sign ("-41" -> {"-", "41"}). (Instructions
// keep Tokenize: the trained models' vocabularies hold their hyphens.)
std::vector<std::string> TokenizeAdvice(std::string_view text);

class Vocabulary {
 public:
  static constexpr int kUnknown = 0;  // id of the unknown-word token
  static constexpr const char* kUnknownWord = "<unk>";

  Vocabulary();
  // Builds from training sentences; words seen fewer than `min_count` times map to <unk> (so the
  // unknown embedding is trained on real rare words).
  static Vocabulary Build(const std::vector<std::vector<std::string>>& sentences, int min_count);
  static Vocabulary FromWords(std::vector<std::string> words);  // words[0] must be <unk>

  int Id(const std::string& word) const;  // kUnknown if absent
  std::vector<int> Encode(const std::vector<std::string>& tokens) const;
  int size() const { return static_cast<int>(words_.size()); }
  const std::vector<std::string>& words() const { return words_; }

 private:
  std::vector<std::string> words_;
  std::unordered_map<std::string, int> ids_;
};

}  // namespace blocks::learn
