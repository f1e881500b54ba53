; A forklift in a warehouse aisle: mislabelled parcels, padlocked cages, full bays and dark aisles.
(define (domain warehouse)
  (:requirements :strips :typing :negative-preconditions :conditional-effects)
  (:types
    spot - object
    shelf - spot
    dock - spot
    cage - object
    chute - object
    parcel - object
    switch - object
    sku - object
  )
  (:constants battery - sku bolts - sku glassware - sku)
  (:predicates
    (rests_on ?p - parcel ?s - spot)  ; parcel p stands on spot s
    (caged ?p - parcel ?c - cage)  ; parcel p is stored in cage c
    (returned ?p - parcel ?r - chute)  ; p went down the returns chute
    (carrying ?p - parcel)  ; the forklift carries parcel p
    (forks_free)  ; the forklift carries nothing
    (labelled ?p - parcel ?k - sku)  ; p's shipping label says it holds k
    (holds_sku ?p - parcel ?k - sku)  ; p really holds k (labels are sometimes wrong)
    (gate_open ?c - cage)  ; the gate of cage c is open
    (gate_locked ?c - cage)  ; the gate of cage c is padlocked
    (bay_free ?c - cage)  ; cage c has room for a parcel
    (gate_jammed ?c - cage)  ; the gate of cage c was forced and jams
    (lights_on)  ; the aisle lights are on
    (fragile ?p - parcel)  ; p carries a FRAGILE sticker: glass inside
    (misshipped ?p - parcel)  ; p was shipped back although not recalled
  )
  ; Slide the forks under parcel p on spot s and lift it.
  (:action lift
    :parameters (?p - parcel ?s - spot)
    :precondition (and (rests_on ?p ?s) (forks_free))
    :effect (and (carrying ?p) (not (rests_on ?p ?s)) (not (forks_free))))
  ; Set the carried parcel p down on spot s.
  (:action lower
    :parameters (?p - parcel ?s - spot)
    :precondition (and (carrying ?p))
    :effect (and (rests_on ?p ?s) (not (carrying ?p)) (forks_free)))
  ; Swing the gate of cage c open.
  (:action open_gate
    :parameters (?c - cage)
    :precondition (and (not (gate_open ?c)) (forks_free) (not (gate_jammed ?c)) (lights_on))
    :effect (and
      (when (not (gate_locked ?c)) (gate_open ?c))
      (when (gate_locked ?c) (gate_jammed ?c))))
  ; Swing the gate of cage c shut.
  (:action close_gate
    :parameters (?c - cage)
    :precondition (and (gate_open ?c) (forks_free))
    :effect (not (gate_open ?c)))
  ; Put the carried parcel p into the open cage c (a cage holds one parcel).
  (:action store
    :parameters (?p - parcel ?c - cage)
    :precondition (and (carrying ?p) (gate_open ?c) (bay_free ?c))
    :effect (and (caged ?p ?c) (not (bay_free ?c)) (not (carrying ?p)) (forks_free)))
  ; Take parcel p out of the open cage c.
  (:action retrieve
    :parameters (?p - parcel ?c - cage)
    :precondition (and (caged ?p ?c) (gate_open ?c) (forks_free) (lights_on))
    :effect (and (carrying ?p) (not (caged ?p ?c)) (bay_free ?c) (not (forks_free))))
  ; Tip the carried parcel p down the returns chute r (only recalled bolts go back).
  (:action send_back
    :parameters (?p - parcel ?r - chute)
    :precondition (and (carrying ?p))
    :effect (and
      (when (holds_sku ?p bolts) (and (returned ?p ?r) (not (carrying ?p)) (forks_free)))
      (when (not (holds_sku ?p bolts)) (and (misshipped ?p) (returned ?p ?r) (not (carrying ?p)) (forks_free)))))
  ; Press switch w so that the aisle lights are on (pressing it again keeps them on).
  (:action switch_on_lights
    :parameters (?w - switch)
    :precondition (and)
    :effect (lights_on))
  ; Open the inspection flap of parcel p and read what it really holds.
  (:action scan
    :parameters (?p - parcel)
    :precondition (and (lights_on))
    :effect (and))
  ; Try the latch of cage c gently to find out whether it is padlocked (never forces it).
  (:action check_gate
    :parameters (?c - cage)
    :precondition (and (lights_on) (forks_free))
    :effect (and))
  ; Shine a torch through the mesh of unlocked cage c to see what it holds.
  (:action peek_in
    :parameters (?c - cage)
    :precondition (and (lights_on) (forks_free) (not (gate_locked ?c)))
    :effect (and))
)
