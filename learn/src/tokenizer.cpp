#include "blocks/learn/tokenizer.h"

#include <algorithm>
#include <cctype>
#include <map>
#include <stdexcept>

namespace blocks::learn {

std::vector<std::string> Tokenize(std::string_view text) {
  std::vector<std::string> tokens;
  std::string word;
  auto flush = [&] {
    if (!word.empty()) tokens.push_back(std::move(word));
    word.clear();
  };
  for (char raw : text) {
    const auto c = static_cast<unsigned char>(raw);
    if (std::isalnum(c) || c >= 0x80) {  // bytes of UTF-8 sequences stay inside words
      word.push_back(static_cast<char>(std::tolower(c)));
    } else if (std::isspace(c)) {
      flush();
    } else {
      flush();
      tokens.emplace_back(1, static_cast<char>(c));
    }
  }
  flush();
  return tokens;
}

std::vector<std::string> TokenizeAdvice(std::string_view text) {
  std::string t(text);
  for (size_t i = 0; i < t.size(); ++i)
    if (t[i] == '-' && !(i + 1 < t.size() && std::isdigit(static_cast<unsigned char>(t[i + 1])))) t[i] = ' ';
  return Tokenize(t);
}

Vocabulary::Vocabulary() {
  words_.push_back(kUnknownWord);
  ids_[kUnknownWord] = kUnknown;
}

Vocabulary Vocabulary::Build(const std::vector<std::vector<std::string>>& sentences, int min_count) {
  std::map<std::string, int> counts;  // ordered: ids do not depend on hash order
  for (const auto& s : sentences)
    for (const auto& w : s) ++counts[w];
  Vocabulary v;
  for (const auto& [w, n] : counts) {
    if (n >= min_count && w != kUnknownWord) {
      v.ids_[w] = static_cast<int>(v.words_.size());
      v.words_.push_back(w);
    }
  }
  return v;
}

Vocabulary Vocabulary::FromWords(std::vector<std::string> words) {
  if (words.empty() || words[0] != kUnknownWord)
    throw std::runtime_error("vocabulary must start with " + std::string(kUnknownWord));
  Vocabulary v;
  v.words_.clear();
  v.ids_.clear();
  for (size_t i = 0; i < words.size(); ++i) {
    if (!v.ids_.emplace(words[i], static_cast<int>(i)).second)
      throw std::runtime_error("vocabulary lists the word '" + words[i] + "' twice");
  }
  v.words_ = std::move(words);
  return v;
}

int Vocabulary::Id(const std::string& word) const {
  auto it = ids_.find(word);
  return it == ids_.end() ? kUnknown : it->second;
}

std::vector<int> Vocabulary::Encode(const std::vector<std::string>& tokens) const {
  std::vector<int> ids;
  ids.reserve(tokens.size());
  for (const auto& t : tokens) ids.push_back(Id(t));
  return ids;
}

}  // namespace blocks::learn
