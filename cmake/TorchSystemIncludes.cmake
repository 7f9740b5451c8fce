# Torch headers are not ours: mark them system headers so that -Wall -Wextra
# (and the sanitizer builds) report only our own code. Include after
# find_package(Torch).
foreach(t torch torch_library torch_cpu c10)
  if(TARGET ${t})
    get_target_property(_inc ${t} INTERFACE_INCLUDE_DIRECTORIES)
    if(_inc)
      set_target_properties(${t} PROPERTIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES "${_inc}")
    endif()
  endif()
endforeach()
