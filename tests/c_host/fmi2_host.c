/* A minimal FMI 2.0 co-simulation host, independent of Python and fmpy.
 *
 * usage: fmi2_host UNZIPPED_FMU MODEL_IDENTIFIER GUID STEP N_IN N_OUT IN_VRS OUT_VRS < inputs > outputs
 *   IN_VRS / OUT_VRS: comma-separated value references.
 *   stdin: one line of N_IN numbers for t0 (set during initialization), then one per step.
 *   stdout: one line of N_OUT outputs after initialization, then one after each step.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef int fmi2Status;
typedef const char *fmi2String;
typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s %d %s] ", name, status, category);
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}

static void *sym(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (!f) { fprintf(stderr, "missing symbol %s\n", name); exit(3); }
    return f;
}

static int parse_vrs(const char *text, fmi2ValueReference *out, int n) {
    char *copy = strdup(text), *tok = strtok(copy, ",");
    int i = 0;
    while (tok && i < n) { out[i++] = (fmi2ValueReference)atoi(tok); tok = strtok(NULL, ","); }
    free(copy);
    return i;
}

#define CHECK(call) do { fmi2Status s_ = (call); if (s_ > 1) { \
    fprintf(stderr, "%s failed with status %d\n", #call, s_); return 4; } } while (0)

int main(int argc, char **argv) {
    if (argc != 9) { fprintf(stderr, "usage: see source\n"); return 2; }
    const char *dir = argv[1], *model = argv[2], *guid = argv[3];
    double h = atof(argv[4]);
    int n_in = atoi(argv[5]), n_out = atoi(argv[6]);
    fmi2ValueReference in_vr[64], out_vr[64];
    fmi2Real in[64], out[64];
    if (n_in > 64 || n_out > 64 || parse_vrs(argv[7], in_vr, n_in) != n_in ||
        parse_vrs(argv[8], out_vr, n_out) != n_out) { fprintf(stderr, "bad vrs\n"); return 2; }

    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
    snprintf(resources, sizeof resources, "file://%s/resources", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 3; }

    fmi2Component (*instantiate)(fmi2String, int, fmi2String, fmi2String,
                                 const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean) =
        sym(lib, "fmi2Instantiate");
    fmi2Status (*setup)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real) =
        sym(lib, "fmi2SetupExperiment");
    fmi2Status (*enter)(fmi2Component) = sym(lib, "fmi2EnterInitializationMode");
    fmi2Status (*exit_init)(fmi2Component) = sym(lib, "fmi2ExitInitializationMode");
    fmi2Status (*set_real)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *) =
        sym(lib, "fmi2SetReal");
    fmi2Status (*get_real)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *) =
        sym(lib, "fmi2GetReal");
    fmi2Status (*do_step)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean) =
        sym(lib, "fmi2DoStep");
    fmi2Status (*terminate)(fmi2Component) = sym(lib, "fmi2Terminate");
    void (*free_instance)(fmi2Component) = sym(lib, "fmi2FreeInstance");

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("c-host", 1, guid, resources, &callbacks, 0, 0);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 4; }
    CHECK(setup(c, 0, 0.0, 0.0, 0, 0.0));
    CHECK(enter(c));
    for (long k = 0;; k++) {
        for (int i = 0; i < n_in; i++)
            if (scanf("%lf", &in[i]) != 1) goto done;
        CHECK(set_real(c, in_vr, n_in, in));
        if (k == 0) CHECK(exit_init(c));
        else CHECK(do_step(c, (k - 1) * h, h, 1));
        CHECK(get_real(c, out_vr, n_out, out));
        for (int i = 0; i < n_out; i++) printf(i ? ",%.17g" : "%.17g", out[i]);
        printf("\n");
    }
done:
    CHECK(terminate(c));
    free_instance(c);
    return 0;
}
