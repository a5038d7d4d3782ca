/*
 * grid_sweep_sampler.c: `grid-sweep`, a seebelow sampler written in C (docs/plugins.md,
 * "Writing a plugin in C").
 *
 * It sweeps the grid's valid cells boustrophedon-wise (row v = 0 left to right, row 1 right to
 * left, …) and proposes every `stride`-th of them: after n palpations it proposes the
 * (n · stride)-th valid cell of the sweep (0-based); past its end, the grid is exhausted. Deterministic, no model: its
 * estimate is each palpated cell's measured stiffness (N/m) and hit, zero elsewhere, and the
 * one number `model` reports (summary.json's `sampler_model`) is its stride,
 * `grid_sweep.stride_cells`.
 *
 * Config (read from the flat entries of `SeebelowCreateContext.config`, not from the TOML text):
 *   stride           integer >= 1, default 1
 *   fail_at_propose  integer >= 0, default 0: the n-th `propose` fails (a test of error paths)
 *
 * Build:  cc -shared -fPIC -O2 -std=c11 -Wall -Werror -I core/sdk/include \
 *             examples/c/grid_sweep_sampler.c -o DIR/libseebelow_plugin_grid_sweep.so
 * List:   seebelow plugins --plugin-path DIR
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "seebelow_plugin.h"

#define SB_STR(literal) {(const uint8_t *)(literal), sizeof(literal) - 1}

#define PLUGIN_NAME "grid-sweep"

/* ---- errors: thread-local, read by the host through `last_error` right after a failure ---- */

static _Thread_local uint32_t error_kind;
static _Thread_local char error_message[512];
static _Thread_local char error_key[128];

static SeebelowStatus fail(uint32_t kind, const char *key, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vsnprintf(error_message, sizeof error_message, format, args);
    va_end(args);
    snprintf(error_key, sizeof error_key, "%s", key ? key : "");
    error_kind = kind;
    return SEEBELOW_STATUS_ERROR;
}

static SeebelowErrorInfo last_error(void) {
    SeebelowErrorInfo info = {
        .kind = error_kind,
        .message = {(const uint8_t *)error_message, strlen(error_message)},
        .key = {(const uint8_t *)error_key, strlen(error_key)},
    };
    return info;
}

/* ---- logging through the host ---- */

static SeebelowHostApi host;
static int have_host;

static void set_host(const SeebelowHostApi *api) {
    if (api) {
        host = *api;
        have_host = 1;
    }
}

static void log_info(const char *message) {
    if (have_host && host.log) {
        SeebelowAbiStr target = SB_STR(PLUGIN_NAME);
        SeebelowAbiStr text = {(const uint8_t *)message, strlen(message)};
        host.log(SEEBELOW_LOG_INFO, target, text);
    }
}

/* ---- the instance ---- */

typedef struct Sweep {
    int64_t stride;
    int64_t fail_at_propose;
    uint32_t proposals;
    /* what `observe` saw, for the estimate */
    SeebelowObservation *observed;
    size_t observed_len, observed_cap;
    /* buffers behind the views handed to the host (valid until the next call) */
    uint32_t *order;
    size_t order_cap;
    SeebelowCellEstimate *estimate;
    size_t estimate_cap;
    SeebelowAbiModelValue model[1];
} Sweep;

static int key_is(SeebelowAbiStr key, const char *name) {
    size_t n = strlen(name);
    return key.len == n && memcmp(key.ptr, name, n) == 0;
}

/* An integer entry in [min, max], or a config error naming the key. */
static SeebelowStatus read_int(const SeebelowConfigEntry *e, const char *name, int64_t min,
                               int64_t max, int64_t *out) {
    if (e->kind != SEEBELOW_CONFIG_INT) {
        return fail(SEEBELOW_ERROR_KIND_CONFIG, name, "%s must be an integer", name);
    }
    if (e->int_value < min || e->int_value > max) {
        return fail(SEEBELOW_ERROR_KIND_CONFIG, name,
                    "%s must be an integer from %lld to %lld, not %lld", name, (long long)min,
                    (long long)max, (long long)e->int_value);
    }
    *out = e->int_value;
    return SEEBELOW_STATUS_OK;
}

static SeebelowStatus create(SeebelowAbiStr config_text, const SeebelowCreateContext *ctx,
                             void **out) {
    (void)config_text; /* the same table as TOML: a C plugin reads ctx->config instead */
    if (!ctx || !out) {
        return fail(SEEBELOW_ERROR_KIND_INPUT, NULL, "create: null context or output pointer");
    }
    int64_t stride = 1, fail_at_propose = 0;
    for (size_t i = 0; i < ctx->config.len; i++) {
        const SeebelowConfigEntry *e = &ctx->config.ptr[i];
        SeebelowStatus st;
        if (key_is(e->key, "stride")) {
            st = read_int(e, "stride", 1, 1000000, &stride);
        } else if (key_is(e->key, "fail_at_propose")) {
            st = read_int(e, "fail_at_propose", 0, UINT32_MAX, &fail_at_propose);
        } else {
            char key[128];
            snprintf(key, sizeof key, "%.*s", (int)e->key.len, (const char *)e->key.ptr);
            st = fail(SEEBELOW_ERROR_KIND_CONFIG, key,
                      "unknown field `%s`, expected `stride` or `fail_at_propose`", key);
        }
        if (st != SEEBELOW_STATUS_OK) {
            return st;
        }
    }
    Sweep *s = calloc(1, sizeof *s);
    if (!s) {
        return fail(SEEBELOW_ERROR_KIND_INTERNAL, NULL, "out of memory");
    }
    s->stride = stride;
    s->fail_at_propose = fail_at_propose;
    char line[96];
    snprintf(line, sizeof line, "sweeping every %lld-th valid cell", (long long)stride);
    log_info(line);
    *out = s;
    return SEEBELOW_STATUS_OK;
}

static void destroy(void *instance) {
    Sweep *s = instance;
    if (s) {
        free(s->observed);
        free(s->order);
        free(s->estimate);
        free(s);
    }
}

/* Grows `*buf` to hold `n` elements of `size` bytes; 0 when out of memory. */
static int reserve(void **buf, size_t *cap, size_t n, size_t size) {
    if (n <= *cap) {
        return 1;
    }
    size_t want = *cap ? *cap : 16;
    while (want < n) {
        want *= 2;
    }
    void *grown = realloc(*buf, want * size);
    if (!grown) {
        return 0;
    }
    *buf = grown;
    *cap = want;
    return 1;
}

static SeebelowStatus propose(void *instance, const SeebelowAbiGrid *grid,
                              SeebelowAbiSliceObservation history, SeebelowAbiProposal *out) {
    Sweep *s = instance;
    if (!s || !grid || !out) {
        return fail(SEEBELOW_ERROR_KIND_INPUT, NULL, "propose: null pointer");
    }
    s->proposals++;
    if (s->fail_at_propose != 0 && s->proposals == (uint64_t)s->fail_at_propose) {
        return fail(SEEBELOW_ERROR_KIND_INTERNAL, NULL, "injected error at propose %u",
                    (unsigned)s->proposals);
    }
    uint32_t nu = grid->info.nu, nv = grid->info.nv;
    if ((size_t)nu * nv != grid->cells.len) {
        return fail(SEEBELOW_ERROR_KIND_INPUT, NULL, "grid of %u x %u cells has %zu cells", nu,
                    nv, grid->cells.len);
    }
    if (!reserve((void **)&s->order, &s->order_cap, grid->cells.len, sizeof *s->order)) {
        return fail(SEEBELOW_ERROR_KIND_INTERNAL, NULL, "out of memory");
    }
    size_t valid = 0;
    for (uint32_t v = 0; v < nv; v++) {
        for (uint32_t k = 0; k < nu; k++) {
            uint32_t u = (v % 2 == 0) ? k : nu - 1 - k;
            uint32_t index = v * nu + u;
            if (grid->cells.ptr[index].valid) {
                s->order[valid++] = index;
            }
        }
    }
    /* proposal n (n palpations so far) is the (n · stride)-th valid cell of the sweep */
    uint64_t at = (uint64_t)history.len * (uint64_t)s->stride;
    if (at >= valid) {
        out->exhausted = 1;
        out->cell = 0;
    } else {
        out->exhausted = 0;
        out->cell = s->order[at];
    }
    return SEEBELOW_STATUS_OK;
}

static SeebelowStatus observe(void *instance, const SeebelowObservation *observation) {
    Sweep *s = instance;
    if (!s || !observation) {
        return fail(SEEBELOW_ERROR_KIND_INPUT, NULL, "observe: null pointer");
    }
    if (!isfinite(observation->stiffness)) {
        return fail(SEEBELOW_ERROR_KIND_INPUT, NULL, "stiffness is not finite");
    }
    if (!reserve((void **)&s->observed, &s->observed_cap, s->observed_len + 1,
                 sizeof *s->observed)) {
        return fail(SEEBELOW_ERROR_KIND_INTERNAL, NULL, "out of memory");
    }
    s->observed[s->observed_len++] = *observation;
    return SEEBELOW_STATUS_OK;
}

static SeebelowStatus estimate(void *instance, const SeebelowAbiGrid *grid,
                               SeebelowAbiSliceCellEstimate *out) {
    Sweep *s = instance;
    if (!s || !grid || !out) {
        return fail(SEEBELOW_ERROR_KIND_INPUT, NULL, "estimate: null pointer");
    }
    size_t n = grid->cells.len;
    if (!reserve((void **)&s->estimate, &s->estimate_cap, n, sizeof *s->estimate)) {
        return fail(SEEBELOW_ERROR_KIND_INTERNAL, NULL, "out of memory");
    }
    memset(s->estimate, 0, n * sizeof *s->estimate);
    for (size_t i = 0; i < s->observed_len; i++) {
        const SeebelowObservation *o = &s->observed[i];
        if (o->cell < n) {
            s->estimate[o->cell].mean = o->stiffness;
            s->estimate[o->cell].p_tumor = o->hit ? 1.0 : 0.0;
        }
    }
    out->ptr = s->estimate;
    out->len = n;
    return SEEBELOW_STATUS_OK;
}

/* The named numbers behind the estimate: the stride, from a buffer inside the instance. */
static SeebelowStatus model(void *instance, SeebelowAbiSliceAbiModelValue *out) {
    Sweep *s = instance;
    if (!s || !out) {
        return fail(SEEBELOW_ERROR_KIND_INPUT, NULL, "model: null pointer");
    }
    SeebelowAbiModelValue stride = {SB_STR("grid_sweep.stride_cells"), (double)s->stride};
    s->model[0] = stride;
    out->ptr = s->model;
    out->len = 1;
    return SEEBELOW_STATUS_OK;
}

/* ---- the library ---- */

static const SeebelowSamplerVtable sampler_vtable = {
    .propose = propose,
    .observe = observe,
    .estimate = estimate,
    .model = model,
};

static const SeebelowPluginDescriptor plugins[] = {{
    .name = SB_STR(PLUGIN_NAME),
    .role = SEEBELOW_ROLE_SAMPLER,
    .version = SB_STR("0.1.0"),
    .description = SB_STR("Boustrophedon sweep of the valid cells, every stride-th (C)"),
    .default_config = SB_STR("stride = 1\nfail_at_propose = 0\n"),
    .default_config_error = SB_STR(""),
    .create = create,
    .destroy = destroy,
    .vtable = &sampler_vtable,
}};

static const SeebelowLibraryDescriptor library = {
    .abi_version = SEEBELOW_ABI_VERSION,
    .sdk_version = SB_STR(SEEBELOW_SDK_VERSION),
    .library_name = SB_STR("grid-sweep-c"),
    .plugins = {plugins, sizeof plugins / sizeof plugins[0]},
    .set_host = set_host,
    .last_error = last_error,
};

uint32_t seebelow_abi_version(void) { return SEEBELOW_ABI_VERSION; }

const SeebelowLibraryDescriptor *seebelow_library(void) { return &library; }
