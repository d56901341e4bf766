/* edbench info DIR [--json] */
#include <stdio.h>
#include <string.h>

#include "cli.h"
#include "dataset.h"

int cmd_info(int argc, char **argv)
{
    ed_args a = {argc, argv, 1, "info"};
    const char *dir = NULL;
    int json = 0;
    while (a.i < argc) {
        if (ed_arg_flag(&a, "--help") || ed_arg_flag(&a, "-h")) {
            puts("usage: edbench info DIR [--json]\n  vertices, tets, samples, markers, parameter, "
                 "model");
            return 0;
        }
        if (ed_arg_common(&a))
            continue;
        if (ed_arg_set(&a, "--json", &json))
            continue;
        if (ed_arg_positional(&a, &dir))
            continue;
        ed_arg_unknown(&a);
    }
    if (!dir)
        ed_die("info: dataset folder required");
    ed_dataset ds;
    ed_err err = {{0}};
    if (ed_dataset_load(dir, &ds, &err)) {
        fprintf(stderr, "edbench: %s\n", err.msg);
        return 1;
    }
    long markers = 0;
    for (int j = 0; j < ds.nsamples; j++)
        markers += ds.samples[j].nmarker;
    /* markers: per sample when all samples agree, else the total */
    int same = 1;
    for (int j = 1; j < ds.nsamples; j++)
        if (ds.samples[j].nmarker != ds.samples[0].nmarker)
            same = 0;
    long mk = same ? ds.samples[0].nmarker : markers;
    if (json)
        printf("{\"vertices\":%d,\"tets\":%d,\"samples\":%d,\"markers\":%ld,\"parameter\":\"%s\","
               "\"model\":\"%s\"}\n",
               ds.mesh.nv, ds.mesh.nt, ds.nsamples, mk, ed_param_name(ds.mat.param),
               ed_model_name(ds.mat.model));
    else
        printf("%s: %d vertices, %d tets, %d samples, %ld markers%s, parameter %s, model %s\n",
               ds.name, ds.mesh.nv, ds.mesh.nt, ds.nsamples, mk, same ? " per sample" : " in all",
               ed_param_name(ds.mat.param), ed_model_name(ds.mat.model));
    ed_dataset_free(&ds);
    return 0;
}
