add_library(cavsim_reports output_files.cpp deformed_output.cpp sweep_report.cpp trace_plot.cpp)
add_library(cavsim::reports ALIAS cavsim_reports)
target_include_directories(cavsim_reports PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(cavsim_reports PUBLIC cavsim::sim nlohmann_json::nlohmann_json)
