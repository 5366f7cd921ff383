# Thin executables (STYLE.md #11): option parsing and calls into the library only.
add_subdirectory(loopbound)
add_subdirectory(gen_tables)
add_subdirectory(make_data)
add_subdirectory(examples)
