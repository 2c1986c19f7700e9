# The unity batches are named (UNITY_GROUP), not counted: a file split in two stays in its batch,
# so the code that inlines across files, and with it every figure's last bit, stays as it was.
set(blocks_learn_batch0 src/data.cpp src/data_verify.cpp src/tokenizer.cpp src/metric.cpp src/layers.cpp src/optim.cpp
    src/baseline.cpp src/block_features.cpp src/baseline_names.cpp src/baseline_predictor.cpp src/lstm_engine.cpp)
set(blocks_learn_batch1 src/model_io.cpp src/train.cpp src/advice.cpp src/advice_reader.cpp src/grounding.cpp
    src/grounding_train.cpp src/grounded_advice.cpp src/grounding_io.cpp src/advice_model.cpp src/rng.cpp
    src/region_classifier.cpp)
set(blocks_learn_batch2 src/bootstrap.cpp src/json_strict.cpp)
add_library(blocks_learn ${blocks_learn_batch0} ${blocks_learn_batch1} ${blocks_learn_batch2})
set_target_properties(blocks_learn PROPERTIES UNITY_BUILD_MODE GROUP)
foreach(batch 0 1 2)
  set_source_files_properties(${blocks_learn_batch${batch}} PROPERTIES UNITY_GROUP learn_${batch})
endforeach()
target_include_directories(blocks_learn PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> PRIVATE src)
target_link_libraries(blocks_learn
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE ZLIB::ZLIB OpenSSL::Crypto Threads::Threads $<BUILD_INTERFACE:blocks_warnings>)
# Its headers are C++20 (std::type_identity_t), so users of the installed package need it too.
target_compile_features(blocks_learn PUBLIC cxx_std_20)
# Eigen's own threading stays off: parallelism is across models, which keeps results independent
# of the thread count.
target_compile_definitions(blocks_learn PUBLIC EIGEN_DONT_PARALLELIZE)
# In unity batches (the top CMakeLists says why and what guards the figures); Eigen and
# nlohmann/json also parsed once, precompiled.
if(BLOCKS_PCH)
  target_precompile_headers(blocks_learn PRIVATE <Eigen/Dense> <nlohmann/json.hpp> <algorithm> <filesystem> <string> <vector>)
endif()
