/*
 * constant_force_sensor.c: `constant-force`, a seebelow force sensor written in C
 * (docs/plugins.md, "Writing a plugin in C").
 *
 * It reads the same force at every time: `force_n` (N, three components), with the sensor's
 * orientation reported as an IMU would (roll, pitch, yaw = 0), as the Rust `mock-force` does. It
 * shows a config array read from the flat entries: `force_n = [x, y, z]` arrives as the entries
 * `force_n.0`, `force_n.1` and `force_n.2` (integers are accepted through `float_value`).
 *
 * Build:  cc -shared -fPIC -O2 -std=c11 -Wall -Werror -I core/sdk/include \
 *             examples/c/constant_force_sensor.c -o DIR/libseebelow_plugin_constant_force.so
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "seebelow_plugin.h"

#define SB_STR(literal) {(const uint8_t *)(literal), sizeof(literal) - 1}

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

static void set_host(const SeebelowHostApi *api) { (void)api; }

/* ---- the instance ---- */

typedef struct ConstantForce {
    SeebelowVec3 force_n;
} ConstantForce;

static SeebelowStatus create(SeebelowAbiStr config_text, const SeebelowCreateContext *ctx,
                             void **out) {
    (void)config_text;
    if (!ctx || !out) {
        return fail(SEEBELOW_ERROR_KIND_INPUT, NULL, "create: null context or output pointer");
    }
    double force[3] = {0.0, 0.0, 0.0};
    int given[3] = {0, 0, 0};
    int any = 0;
    for (size_t i = 0; i < ctx->config.len; i++) {
        const SeebelowConfigEntry *e = &ctx->config.ptr[i];
        char key[128];
        snprintf(key, sizeof key, "%.*s", (int)e->key.len, (const char *)e->key.ptr);
        unsigned index;
        char rest;
        if (strcmp(key, "force_n") == 0) {
            return fail(SEEBELOW_ERROR_KIND_CONFIG, "force_n",
                        "force_n must be an array of three numbers (N)");
        }
        if (sscanf(key, "force_n.%u%c", &index, &rest) != 1) {
            return fail(SEEBELOW_ERROR_KIND_CONFIG, key, "unknown field `%s`, expected `force_n`",
                        key);
        }
        if (index > 2) {
            return fail(SEEBELOW_ERROR_KIND_CONFIG, "force_n",
                        "force_n must have three components (N), not more");
        }
        if (e->kind != SEEBELOW_CONFIG_FLOAT && e->kind != SEEBELOW_CONFIG_INT) {
            return fail(SEEBELOW_ERROR_KIND_CONFIG, "force_n", "force_n must hold numbers (N)");
        }
        if (!isfinite(e->float_value)) {
            return fail(SEEBELOW_ERROR_KIND_CONFIG, "force_n", "force_n must be finite (N)");
        }
        force[index] = e->float_value;
        given[index] = 1;
        any = 1;
    }
    if (any && !(given[0] && given[1] && given[2])) {
        return fail(SEEBELOW_ERROR_KIND_CONFIG, "force_n",
                    "force_n must have three components (N)");
    }
    ConstantForce *s = calloc(1, sizeof *s);
    if (!s) {
        return fail(SEEBELOW_ERROR_KIND_INTERNAL, NULL, "out of memory");
    }
    s->force_n = (SeebelowVec3){force[0], force[1], force[2]};
    *out = s;
    return SEEBELOW_STATUS_OK;
}

static void destroy(void *instance) { free(instance); }

static SeebelowStatus read_sample(void *instance, double t, SeebelowForceSample *out) {
    ConstantForce *s = instance;
    if (!s || !out) {
        return fail(SEEBELOW_ERROR_KIND_INPUT, NULL, "read: null pointer");
    }
    SeebelowForceSample sample = {
        .t = t,
        .force = s->force_n,
        .valid = 1,
        .has_orientation = 1, /* rpy = 0: an IMU reporting the base frame's orientation */
    };
    *out = sample;
    return SEEBELOW_STATUS_OK;
}

/* ---- the library ---- */

static const SeebelowForceSensorVtable sensor_vtable = {.read = read_sample};

static const SeebelowPluginDescriptor plugins[] = {{
    .name = SB_STR("constant-force"),
    .role = SEEBELOW_ROLE_FORCE_SENSOR,
    .version = SB_STR("0.1.0"),
    .description = SB_STR("Force sensor reading a constant force (C)"),
    .default_config = SB_STR("force_n = [0.0, 0.0, 0.0]\n"),
    .default_config_error = SB_STR(""),
    .create = create,
    .destroy = destroy,
    .vtable = &sensor_vtable,
}};

static const SeebelowLibraryDescriptor library = {
    .abi_version = SEEBELOW_ABI_VERSION,
    .sdk_version = SB_STR(SEEBELOW_SDK_VERSION),
    .library_name = SB_STR("constant-force-c"),
    .plugins = {plugins, sizeof plugins / sizeof plugins[0]},
    .set_host = set_host,
    .last_error = last_error,
};

uint32_t seebelow_abi_version(void) { return SEEBELOW_ABI_VERSION; }

const SeebelowLibraryDescriptor *seebelow_library(void) { return &library; }
