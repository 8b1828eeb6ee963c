# drivers: see the top-level CMakeLists.txt for the module layout.
