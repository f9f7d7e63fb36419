# core: numerics of the method and the gait data pipeline. Eigen and Boost only; no Simbody,
# Bullet, GL or httplib. Sub-folders are stages (see core/README.md); one library for them all.
file(GLOB_RECURSE KNEESIM_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(kneesim_core STATIC ${KNEESIM_CORE_SOURCES})
target_include_directories(kneesim_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(kneesim_core PUBLIC Eigen3::Eigen Boost::headers nlohmann_json::nlohmann_json Threads::Threads)
target_compile_definitions(kneesim_core PUBLIC KNEESIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
