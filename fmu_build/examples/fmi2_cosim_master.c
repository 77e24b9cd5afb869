/* A plain C co-simulation master for the FMI 2.0 FMUs of this project (no Python).
 *
 *   cc -o fmi2_cosim_master fmi2_cosim_master.c -ldl
 *   ./fmi2_cosim_master BINARY.so GUID RESOURCE_URI STOP STEP OUT_VRS [VR=VALUE ...]
 *   ./fmi2_cosim_master --cycles N BINARY.so GUID     (instantiate and free N times)
 *
 * OUT_VRS is a comma-separated list of Real value references printed at the end, one
 * "vr value" line each, with 17 significant digits. Messages of the FMU go to stderr.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status;
typedef void (*fmi2CallbackLogger)(void *env, const char *instance, fmi2Status status, const char *category,
                                   const char *message, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*InstantiateFn)(const char *, int, const char *, const char *,
                                       const fmi2CallbackFunctions *, int, int);
typedef void (*FreeFn)(fmi2Component);
typedef fmi2Status (*SetupFn)(fmi2Component, int, double, double, int, double);
typedef fmi2Status (*ComponentFn)(fmi2Component);
typedef fmi2Status (*RealFn)(fmi2Component, const fmi2ValueReference *, size_t, double *);
typedef fmi2Status (*SetRealFn)(fmi2Component, const fmi2ValueReference *, size_t, const double *);
typedef fmi2Status (*DoStepFn)(fmi2Component, double, double, int);

static void logger(void *env, const char *instance, fmi2Status status, const char *category, const char *message, ...) {
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s] status %d %s: ", instance, status, category);
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static void *symbol(void *library, const char *name) {
    void *f = dlsym(library, name);
    if (!f) {
        fprintf(stderr, "missing function %s\n", name);
        exit(2);
    }
    return f;
}

#define CALL(expr)                                                 \
    do {                                                           \
        if ((expr) > 1) {                                          \
            fprintf(stderr, "%s failed\n", #expr);                 \
            return 1;                                              \
        }                                                          \
    } while (0)

int main(int argc, char **argv) {
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    void *library;
    InstantiateFn instantiate;
    FreeFn free_instance;
    fmi2Component c;
    int cycles = 0, first = 1, i;
    if (argc >= 5 && strcmp(argv[1], "--cycles") == 0) {
        cycles = atoi(argv[2]);
        first = 3;
    } else if (argc < 7) {
        fprintf(stderr, "usage: %s BINARY.so GUID RESOURCE_URI STOP STEP OUT_VRS [VR=VALUE ...]\n", argv[0]);
        return 2;
    }
    library = dlopen(argv[first], RTLD_NOW | RTLD_LOCAL);
    if (!library) {
        fprintf(stderr, "cannot load %s: %s\n", argv[first], dlerror());
        return 2;
    }
    instantiate = (InstantiateFn)symbol(library, "fmi2Instantiate");
    free_instance = (FreeFn)symbol(library, "fmi2FreeInstance");
    if (cycles > 0) {
        for (i = 0; i < cycles; i++) {
            c = instantiate("cycle", 1, argv[first + 1], "file:///tmp/", &callbacks, 0, 0);
            if (!c) return 1;
            free_instance(c);
        }
        dlclose(library);
        printf("cycles %d\n", cycles);
        return 0;
    }
    {
        const char *guid = argv[2], *resources = argv[3];
        double stop = atof(argv[4]), step = atof(argv[5]), t = 0.0;
        SetupFn setup = (SetupFn)symbol(library, "fmi2SetupExperiment");
        ComponentFn enter = (ComponentFn)symbol(library, "fmi2EnterInitializationMode");
        ComponentFn exit_init = (ComponentFn)symbol(library, "fmi2ExitInitializationMode");
        ComponentFn terminate = (ComponentFn)symbol(library, "fmi2Terminate");
        SetRealFn set_real = (SetRealFn)symbol(library, "fmi2SetReal");
        RealFn get_real = (RealFn)symbol(library, "fmi2GetReal");
        DoStepFn do_step = (DoStepFn)symbol(library, "fmi2DoStep");
        fmi2ValueReference out[64];
        size_t n_out = 0;
        char *list = argv[6], *token;
        c = instantiate("master", 1, guid, resources, &callbacks, 0, 0);
        if (!c) return 1;
        for (token = strtok(list, ","); token && n_out < 64; token = strtok(NULL, ","))
            out[n_out++] = (fmi2ValueReference)strtoul(token, NULL, 10);
        CALL(setup(c, 1, 1e-10, 0.0, 1, stop));
        for (i = 7; i < argc; i++) { /* parameters and inputs: VR=VALUE */
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[i], NULL, 10);
            const char *eq = strchr(argv[i], '=');
            double value = eq ? atof(eq + 1) : 0.0;
            CALL(set_real(c, &vr, 1, &value));
        }
        CALL(enter(c));
        CALL(exit_init(c));
        while (t < stop - 1e-12 * stop) {
            double h = t + step > stop ? stop - t : step;
            CALL(do_step(c, t, h, 1));
            t += h;
        }
        {
            double values[64];
            size_t k;
            CALL(get_real(c, out, n_out, values));
            for (k = 0; k < n_out; k++) printf("%u %.17g\n", out[k], values[k]);
        }
        CALL(terminate(c));
        free_instance(c);
    }
    dlclose(library);
    return 0;
}
