// Holds the tests' precompiled headers (tests/CMakeLists.txt); runs nothing.
int main() { return 0; }
