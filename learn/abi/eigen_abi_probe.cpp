// Compiled (not run) at configure time with the libraries' own flags: the string below is read out
// of the object file, so the package records the Eigen alignment its libraries were built with
// (learn/CMakeLists.txt; eigen_abi.h.in checks it).
#include <Eigen/Core>

#define BLOCKS_PROBE_STR2(x) #x
#define BLOCKS_PROBE_STR(x) BLOCKS_PROBE_STR2(x)

extern const char kBlocksEigenAbi[];
const char kBlocksEigenAbi[] = "BLOCKS_EIGEN_ABI:" BLOCKS_PROBE_STR(EIGEN_MAX_STATIC_ALIGN_BYTES) ":" BLOCKS_PROBE_STR(
    EIGEN_MAX_ALIGN_BYTES) ":" BLOCKS_PROBE_STR(EIGEN_DEFAULT_ALIGN_BYTES) ":" BLOCKS_PROBE_STR(EIGEN_MALLOC_ALREADY_ALIGNED) ":";
