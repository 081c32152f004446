/* InverterGenerator: private data (none beyond the variable table). */
#ifndef MODEL_H
#define MODEL_H

typedef struct {
    int unused;
} ModelData;

#endif
