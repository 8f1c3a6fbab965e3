/* Loading a shared library on Linux (dlopen) or Windows (LoadLibrary), for the tests' C hosts. */
#ifndef CARCOSIM_TEST_LOADER_H
#define CARCOSIM_TEST_LOADER_H

#ifdef _WIN32
#include <windows.h>
#include <stdio.h>

static inline void *lib_open(const char *path) { return path ? (void *)LoadLibraryA(path) : NULL; }
static inline void *lib_symbol(void *lib, const char *name) { return (void *)GetProcAddress((HMODULE)lib, name); }
static inline void lib_close(void *lib) { FreeLibrary((HMODULE)lib); }
static inline const char *lib_error(void) {
    static char text[64];
    snprintf(text, sizeof text, "Windows error %lu", (unsigned long)GetLastError());
    return text;
}
#else
#include <dlfcn.h>
#include <stddef.h>

static inline void *lib_open(const char *path) { return path ? dlopen(path, RTLD_NOW | RTLD_LOCAL) : NULL; }
static inline void *lib_symbol(void *lib, const char *name) { return dlsym(lib, name); }
static inline void lib_close(void *lib) { dlclose(lib); }
static inline const char *lib_error(void) { return dlerror(); }
#endif

#endif
