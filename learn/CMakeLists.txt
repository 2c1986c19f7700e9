add_library(blocks_learn
  src/data.cpp
  src/tokenizer.cpp
  src/metric.cpp
  src/layers.cpp
  src/optim.cpp
  src/baseline.cpp
  src/lstm_engine.cpp
  src/model_io.cpp
  src/train.cpp
  src/advice.cpp
  src/grounding.cpp
  src/advice_model.cpp
  src/rng.cpp
  src/region_classifier.cpp
  src/bootstrap.cpp
)
target_include_directories(blocks_learn PUBLIC include PRIVATE src)
target_link_libraries(blocks_learn
  PUBLIC Eigen3::Eigen
  PRIVATE nlohmann_json::nlohmann_json ZLIB::ZLIB Threads::Threads blocks_warnings)
# Eigen's own threading stays off: parallelism is across models, which keeps results independent
# of the thread count.
target_compile_definitions(blocks_learn PUBLIC EIGEN_DONT_PARALLELIZE)
