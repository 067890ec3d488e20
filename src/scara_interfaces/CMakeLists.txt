# The cell's interfaces (rosidl: C, C++ and Python type support), built by scripts/build_ws.sh
# from the pinned wheels in .venv (ament_cmake, rosidl_default_generators).
cmake_minimum_required(VERSION 3.16)
project(scara_interfaces C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TimeStats.msg"
  "msg/IterationErrors.msg"
  "msg/LearningEvent.msg"
  "msg/TimingReport.msg"
  "msg/RunStart.msg"
  "msg/RunReport.msg"
  "srv/ResetRun.srv"
  "srv/GetRunReport.srv"
  "srv/GetTiming.srv"
  "action/RunExperiment.action"
  DEPENDENCIES std_msgs
)

# The wheels' exported Python type-support targets name the include folders of the machine
# that built them (/opt/python/cp311-cp311/...), which CMake refuses: keep only the folders
# that exist (this build's Python and NumPy headers come from rosidl_generator_py's own
# find_package(Python3)).
get_property(_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _imported)
  if(_target MATCHES "__rosidl_generator_py$")
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(_dirs)
      set(_kept "")
      foreach(_dir IN LISTS _dirs)
        if(EXISTS "${_dir}")
          list(APPEND _kept "${_dir}")
        endif()
      endforeach()
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
# The underlay: the prefix in which ament_cmake was found (the pinned wheels' .venv, which has
# no setup script of its own). Sourcing the install puts it on AMENT_PREFIX_PATH, so that
# ament_index (ros2 interface show, ros2 pkg) finds the wheels' message packages.
get_filename_component(SCARA_UNDERLAY "${ament_cmake_DIR}/../../.." ABSOLUTE)
if(EXISTS "${SCARA_UNDERLAY}/share/ament_index/resource_index/packages")
  ament_environment_hooks(
    "${CMAKE_CURRENT_SOURCE_DIR}/env-hooks/underlay.dsv.in"
    "${CMAKE_CURRENT_SOURCE_DIR}/env-hooks/underlay.sh.in")
endif()
ament_package()
