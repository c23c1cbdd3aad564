# JSON Schema of an edit (config/edits/<edit>.yaml), checked by hybridscene.render.edits.load_edit.
# Units: metres in the scene's world frame (+Y up), linear RGB radiance / intensity, degrees. File paths are
# relative to the edit file.
$schema: "https://json-schema.org/draft/2020-12/schema"
type: object
additionalProperties: false
required: [cameras]
$defs:
  vec3: {type: array, items: {type: number}, minItems: 3, maxItems: 3}
  rgb: {type: array, items: {type: number, minimum: 0}, minItems: 3, maxItems: 3}
properties:
  description: {type: string, description: what the edit shows}
  exposure_ev: {type: number, description: exposure of the PNG previews (the EXR stays linear), default: 0}
  lights:
    type: object
    additionalProperties: false
    properties:
      capture: {type: boolean, default: true, description: keep the lights the scene was captured under}
      scale: {type: number, minimum: 0, default: 1, description: factor on the capture lights}
      add:
        type: array
        items:
          type: object
          required: [type]
          oneOf:
            - properties:
                type: {const: area}
                center: {$ref: "#/$defs/vec3"}
                size: {type: array, items: {type: number, exclusiveMinimum: 0}, minItems: 2, maxItems: 2}
                radiance: {$ref: "#/$defs/rgb"}
              required: [center, size, radiance]
              additionalProperties: false
            - properties:
                type: {const: point}
                position: {$ref: "#/$defs/vec3"}
                intensity: {$ref: "#/$defs/rgb"}
              required: [position, intensity]
              additionalProperties: false
            - properties:
                type: {const: spot}
                position: {$ref: "#/$defs/vec3"}
                target: {$ref: "#/$defs/vec3"}
                intensity: {$ref: "#/$defs/rgb"}
                cutoff_deg: {type: number, exclusiveMinimum: 0, maximum: 90}
                beam_deg: {type: number, exclusiveMinimum: 0, maximum: 90}
              required: [position, target, intensity]
              additionalProperties: false
            - properties:
                type: {const: environment}
                file: {type: string, description: "latitude-longitude EXR (R G B linear), +Y up"}
                scale: {type: number, minimum: 0}
              required: [file]
              additionalProperties: false
            - properties:
                type: {const: constant}
                radiance: {$ref: "#/$defs/rgb"}
              required: [radiance]
              additionalProperties: false
  objects:
    type: array
    items:
      type: object
      additionalProperties: false
      required: [name, bsdf]
      properties:
        name: {type: string, pattern: "^[A-Za-z0-9_]+$"}
        file: {type: string, description: PLY or OBJ mesh}
        shape: {enum: [sphere, cube, cylinder, disk, rectangle]}
        translate: {$ref: "#/$defs/vec3"}
        scale:
          oneOf:
            - {type: number, exclusiveMinimum: 0}
            - {type: array, items: {type: number, exclusiveMinimum: 0}, minItems: 3, maxItems: 3}
        rotate_y_deg: {type: number}
        bsdf:
          type: object
          required: [type]
          properties: {type: {type: string}}
          description: "any Mitsuba 3 BSDF as a dict, e.g. {type: dielectric, int_ior: 1.5}"
  materials:
    type: array
    items:
      type: object
      additionalProperties: false
      required: [box_min, box_max]
      properties:
        box_min: {$ref: "#/$defs/vec3"}
        box_max: {$ref: "#/$defs/vec3"}
        diffuse_tint: {$ref: "#/$defs/rgb"}
        diffuse: {type: array, items: {type: number, minimum: 0, maximum: 1}, minItems: 3, maxItems: 3}
        specular: {type: array, items: {type: number, minimum: 0, maximum: 1}, minItems: 3, maxItems: 3}
        roughness: {type: number, minimum: 0, maximum: 1}
  cameras:
    type: object
    additionalProperties: false
    properties:
      width: {type: integer, minimum: 1, maximum: 8192}
      height: {type: integer, minimum: 1, maximum: 8192}
      fov_x_deg: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 180}
      views:
        type: array
        items:
          type: object
          required: [name]
          additionalProperties: false
          properties:
            name: {type: string, pattern: "^[A-Za-z0-9_]+$"}
            from_view: {type: string, description: a view of the scene's cameras.json}
            position: {$ref: "#/$defs/vec3"}
            target: {$ref: "#/$defs/vec3"}
          oneOf:
            - required: [from_view]
            - required: [position, target]
      path:
        type: object
        additionalProperties: false
        required: [keys]
        properties:
          frames_between: {type: integer, minimum: 0}
          fps: {type: integer, minimum: 1}
          keys:
            type: array
            items:
              type: object
              additionalProperties: false
              required: [position, target]
              properties:
                position: {$ref: "#/$defs/vec3"}
                target: {$ref: "#/$defs/vec3"}
