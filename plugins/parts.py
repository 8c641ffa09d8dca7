"""``parts``: an offline provider that reads the asset's part labels instead of asking a VLM.

The part labels are the package's (assets split into named parts: a kettle's handle, a knife's blade,
a microwave's door) or, for unsplit assets of common categories, those of a geometric part labeller
(:mod:`uad_lite.plugins.part_labellers`: a bowl's inside and rim, a bottle's cap). Each part with a
template in `TASKS` / `CATEGORY_TASKS` becomes one instruction, mapped to the region (cluster) whose
points overlap that part's points best (intersection over union). Nothing here looks at the images:
the instructions are as good as the part labels.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from uad_lite.annotate.hookspecs import hookimpl
from uad_lite.errors import ConfigError, ProviderError

# part -> task phrasings; "{category}" is the object's category name. The first of each is the
# paper-style "part -- region to act" template that the single-object pipeline asks by default; the rest
# say the same with other words or as a question, so that a head trained on them follows free wording.
TASKS = {
    "handle": ("handle of the {category} -- region to grasp and lift", "handle of the {category} -- region to hold",
               "the {category}'s handle -- where to grip it",
               "Where should a hand hold the {category} to pick it up?"),
    "grip": ("grip of the {category} -- region to hold", "Which part of the {category} is held in the hand?"),
    "knob": ("knob of the {category} -- region to grip and turn", "knob of the {category} -- region to twist",
             "Which part of the {category} do you turn?"),
    "button": ("button of the {category} -- region to press", "buttons of the {category} -- region to push",
               "Where do you press to operate the {category}?"),
    "switch": ("switch of the {category} -- region to flip on or off", "switch of the {category} -- region to press to turn it on",
               "Where do you turn the {category} on?"),
    "lever": ("lever of the {category} -- region to push or pull", "lever of the {category} -- region to press down",
              "Which part of the {category} do you push to work it?"),
    "trigger": ("trigger of the {category} -- region to squeeze", "trigger of the {category} -- region to pull with a finger",
                "Which part of the {category} do you squeeze to use it?"),
    "lid": ("lid of the {category} -- region to grasp and lift off", "lid of the {category} -- region to open",
            "the top cover of the {category} -- region to take off", "What part of the {category} comes off to open it?"),
    "cap": ("cap of the {category} -- region to twist open", "cap of the {category} -- region to screw off",
            "the {category}'s cap -- region to turn to open it", "Which part of the {category} is twisted to open it?"),
    "cork": ("cork of the {category} -- region to pull out",),
    "spout": ("spout of the {category} -- region to pour from", "spout of the {category} -- where the liquid comes out",
              "Which part of the {category} does the liquid flow out of?"),
    "nozzle": ("nozzle of the {category} -- region to aim", "nozzle of the {category} -- where the spray comes out",
               "Which end of the {category} should point at the target?"),
    "door": ("door of the {category} -- region to push closed", "door of the {category} -- region to swing open",
             "Which part of the {category} opens to reach inside?"),
    "drawer": ("front of the drawer of the {category} -- region to push closed",),
    "blade": ("blade of the {category} -- region to cut with", "the sharp blade of the {category} -- region that cuts",
              "Which part of the {category} does the cutting?", "cutting edge of the {category}",
              "What part of the {category} slices things?"),
    "head": ("head of the {category} -- region that does the work", "the working end of the {category}",
             "Which end of the {category} does the job?"),
    "neck": ("neck of the {category} -- region to grasp and pour", "neck of the {category} -- narrow region to hold",
             "Where is the narrow top of the {category} held when pouring?"),
    "rim": ("rim of the {category} -- region to drink from", "rim of the {category} -- the top edge",
            "Where do your lips touch the {category}?"),
    "burner": ("burner of the {category} -- region to place a pot on",),
    "bulb": ("glass bulb of the {category} -- region to hold while screwing it in",),
    "socket": ("screw base of the {category} -- region to insert into the lamp socket",),
    "screen": ("screen of the {category} -- region to lift open", "screen of the {category} -- region that shows the picture",
               "Which part of the {category} do you look at?"),
    "window": ("pane of the {category} -- region to push to slide it open", "glass of the {category} -- region to look through",
               "Which part of the {category} can you see through?"),
    "keyboard": ("keyboard of the {category} -- region to type on", "keys of the {category} -- region to press",
                 "Where do you type on the {category}?"),
    "tines": ("tines of the {category} -- region to pierce food with", "prongs of the {category} -- region to spear food",
              "Which part of the {category} goes into the food?"),
    "soil": ("soil of the {category} -- region to water", "soil in the {category} -- region to pour water onto",
             "Where should the water go when watering the {category}?"),
    "leaves": ("leaves of the {category} -- region to trim", "green leaves of the {category}",
               "Which part of the {category} is green and leafy?"),
    "root": ("body of the {category} -- region to grasp and lift", "the orange root of the {category} -- region to hold",
             "Where do you hold the {category} to pick it up?"),
    "stem": ("stem of the {category} -- region to hold", "stem of the {category} -- thin region to pinch",
             "Which thin part of the {category} do you hold?"),
    "saucer": ("saucer of the {category} -- region to set down", "the small plate under the {category}",
               "Which part sits under the {category}?"),
    # parts that the geometric labellers name
    "inside": ("inside of the {category} -- region to put things in", "inside of the {category} -- region to fill",
               "the hollow inside of the {category}", "What part of the {category} holds its contents?"),
    "edge": ("edge of the {category} -- region to grasp and lift",),
    "surface": ("top surface of the {category} -- region to place things on",
                "top surface of the {category} -- region to set food on", "Where do you put things on the {category}?"),
    "side": ("side of the {category} -- region to grasp and hold",),
    "tip": ("tip of the {category} -- region to press against the work", "the pointed end of the {category}",
            "Which end of the {category} touches the work?"),
    "tube": ("tube of the {category} -- region to squeeze", "the soft tube of the {category} -- region to press to get it out",
             "Where do you squeeze the {category}?"),
    # parts of the factory's home and office objects
    "keys": ("keys of the {category} -- region to type on", "keys of the {category} -- region to press",
             "Where do your fingers go to type on the {category}?"),
    "wheel": ("wheels of the {category} -- region that rolls", "wheel of the {category}", "Which part of the {category} rolls along?"),
    "joystick": ("joystick of the {category} -- region to push with the thumb", "thumbstick of the {category} -- region to tilt",
                 "Which part of the {category} do your thumbs steer with?"),
    "ear cup": ("ear cup of the {category} -- region that goes over the ear", "ear cushion of the {category}",
                "Which part of the {category} covers your ears?"),
    "headband": ("headband of the {category} -- region to hold", "band of the {category} -- region that rests on the head",
                 "Where do you grab the {category} to put them on?"),
    "tape": ("roll of tape on the {category} -- region to pull tape from", "tape roll of the {category}",
             "Where does the tape come from on the {category}?"),
    "eraser": ("eraser of the {category} -- region to rub out mistakes", "rubber end of the {category}",
               "Which end of the {category} erases?"),
    "shade": ("shade of the {category} -- region that spreads the light", "lampshade of the {category}",
              "head of the {category} -- region to tilt toward what needs light", "Which part of the {category} does the light come from?"),
    "face": ("face of the {category} -- region to read the time", "dial of the {category}",
             "Where do you look to tell the time on the {category}?"),
    "picture": ("picture in the {category} -- region that shows the photo", "photo of the {category}",
                "Which part of the {category} shows the picture?"),
    "frame": ("frame of the {category} -- region to hold", "the {category}'s frame -- the border around it",
              "Which part of the {category} runs around its edge?"),
    "outlet": ("outlets of the {category} -- region to plug into", "sockets of the {category} -- where a plug goes",
               "Where do you plug a charger into the {category}?"),
    "strap": ("straps of the {category} -- region to put over the shoulders", "shoulder strap of the {category}",
              "Which part of the {category} goes over your shoulder?"),
    "pocket": ("pocket of the {category} -- region to put small things in", "front pocket of the {category}",
               "Where do small things go on the {category}?"),
    "opening": ("opening of the {category} -- region to put things through", "the opening at the top of the {category}",
                "Where does something go into the {category}?"),
    "brim": ("brim of the {category} -- region to grasp and put on", "brim of the {category} -- region that shades the eyes",
             "Where do you hold the {category} to take it off?"),
    "lens": ("lens of the {category} -- region to look through", "lens of the {category} -- glass region to keep clean",
             "Which part of the {category} do you look through?"),
    "canopy": ("canopy of the {category} -- region that opens to keep off the rain", "fabric of the {category}",
               "Which part of the {category} keeps you dry?"),
    "slot": ("slots of the {category} -- region to put bread in", "slot of the {category} -- opening to insert into",
             "Where does the bread go in the {category}?"),
    "carafe": ("carafe of the {category} -- region to pour coffee from", "glass pot of the {category}",
               "Which part of the {category} holds the brewed coffee?"),
    "scrubber": ("scrubbing side of the {category} -- region to scrub with", "rough side of the {category}",
                 "Which side of the {category} scrubs off stuck food?"),
    "pump": ("pump of the {category} -- region to press down", "pump head of the {category} -- region to push for soap",
             "Where do you press to get soap out of the {category}?"),
    "teeth": ("teeth of the {category} -- region to pull through hair", "the fine teeth of the {category}",
              "Which part of the {category} goes through your hair?"),
    "bristles": ("bristles of the {category} -- region to brush with", "bristles of the {category} -- region that touches the surface",
                 "Which part of the {category} has the bristles?"),
    "pedal": ("pedal of the {category} -- region to step on", "foot pedal of the {category} -- region to press to lift the lid",
              "Where do you step to open the {category}?"),
    "jaws": ("jaws of the {category} -- region to grip with", "jaws of the {category} -- region to clamp onto a wire",
             "Which part of the {category} grips things?"),
    "seat": ("seat of the {category} -- region to sit on", "seat of the {category}", "Where do you sit on the {category}?"),
    "backrest": ("backrest of the {category} -- region to lean against", "back of the {category} -- region to grasp and pull out",
                 "Which part of the {category} supports your back?"),
    "legs": ("legs of the {category} -- region to grasp and move it", "legs of the {category}",
             "Which parts of the {category} stand on the floor?"),
    "shelf": ("shelf of the {category} -- region to put things on", "shelves of the {category} -- region to store books on",
              "Where do you put books on the {category}?"),
    "wick": ("wick of the {category} -- region to light", "wick of the {category} -- region to hold a flame to",
             "Which part of the {category} do you light?"),
    "tissue": ("tissue in the {category} -- region to pull out", "the tissue sticking out of the {category}",
               "What do you pull to get a tissue from the {category}?"),
    "clip": ("clip of the {category} -- region to press open", "clip of the {category} -- region that holds the paper",
             "Which part of the {category} holds the pages down?"),
    "straw": ("straw of the {category} -- region to drink from", "straw of the {category}", "Which part of the {category} do you sip through?"),
}
FOOD = ("bowl", "pot", "pan", "saucepan", "wok", "ramekin", "casserole")
DRINK = ("cup", "mug", "glass", "tumbler", "goblet", "beaker", "jug", "pitcher")
BOXES = ("bin", "basket", "crate", "tray", "caddy", "drainer", "colander", "trash can")
OPENS = ("cabinet", "microwave", "fridge", "refrigerator", "oven", "stove", "door", "drawer", "window", "box", "safe")
# (words or phrases in the category, part) -> phrasings that fit that kind of object better; the entry
# whose phrase matches most words of the category wins ("alarm clock" over "clock"), ties in order.
CATEGORY_TASKS = {
    (("hammer", "mallet"), "head"): ("head of the {category} -- region to strike with", "face of the {category} -- region that hits the nail",
                                     "the striking head of the {category}", "Which part of the {category} pounds the nail in?",
                                     "Where does the {category} hit?"),
    (("knife",), "blade"): ("blade of the {category} -- region to cut with", "edge of the {category} -- sharp region that slices",
                            "the cutting edge of the {category}", "Which part of the {category} slices the bread?"),
    (("scissors", "shears"), "blade"): ("blades of the {category} -- region to cut with", "blades of the {category} -- region that snips paper",
                                        "Which part of the {category} closes on the paper to cut it?"),
    (("peeler",), "blade"): ("blade of the {category} -- region to peel with", "blade of the {category} -- region that takes off the skin",
                             "Which part of the {category} shaves the peel off?"),
    (("tape dispenser",), "blade"): ("cutter of the {category} -- region to tear the tape on", "serrated edge of the {category}",
                                     "Where do you tear the tape off on the {category}?"),
    (("saw",), "blade"): ("blade of the {category} -- region to cut wood with", "toothed blade of the {category}",
                          "Which part of the {category} goes back and forth through the wood?"),
    (("razor",), "blade"): ("blade of the {category} -- region that shaves", "the sharp strip of the {category}",
                            "Which part of the {category} cuts the hair?"),
    (("razor",), "head"): ("head of the {category} -- region to glide over the skin", "shaving head of the {category}",
                           "Which end of the {category} touches the face?"),
    (("whisk",), "head"): ("wire loops of the {category} -- region to beat with", "head of the {category} -- region that whips",
                           "Which part of the {category} goes into the eggs?"),
    (("mop",), "head"): ("head of the {category} -- region to wipe the floor with", "mop head of the {category}",
                         "Which part of the {category} gets wet?"),
    (("broom", "hairbrush"), "head"): ("head of the {category} -- region that holds the bristles", "the {category}'s head",
                                       "Which part of the {category} do the bristles stick out of?"),
    (("wrench", "spanner"), "head"): ("jaw of the {category} -- region to fit around the nut", "head of the {category} -- region that grips the bolt",
                                      "Which end of the {category} goes on the nut?"),
    (("rubber duck", "teddy bear"), "head"): ("head of the {category} -- region to pat", "the {category}'s head",
                                              "Which part of the {category} has its face?"),
    (("stapler",), "top"): ("top of the {category} -- region to press down", "arm of the {category} -- region to push down to staple",
                            "Where do you press to staple with the {category}?"),
    (("phone", "calculator", "tablet"), "screen"): ("screen of the {category} -- region that shows the display",
                                                    "display of the {category} -- region to read", "Which part of the {category} do you look at?"),
    (("computer mouse", "mouse"), "button"): ("buttons of the {category} -- region to click", "left button of the {category} -- region to press with a finger",
                                              "Where do you click on the {category}?"),
    (("computer mouse", "mouse"), "wheel"): ("scroll wheel of the {category} -- region to roll to scroll",
                                             "wheel of the {category} -- region to turn with a finger", "Which part of the {category} scrolls the page?"),
    (("remote",), "button"): ("buttons of the {category} -- region to press to change the channel", "keys of the {category} -- region to push",
                              "Where do you press to turn up the volume with the {category}?"),
    (("game controller", "gamepad"), "button"): ("buttons of the {category} -- region to press with the thumb", "action buttons of the {category}",
                                                 "Which part of the {category} makes the character jump?"),
    (("game controller", "gamepad"), "grip"): ("grips of the {category} -- region to hold in both hands", "handles of the {category} -- where the palms go",
                                               "Where do your hands hold the {category}?"),
    (("calculator",), "button"): ("keys of the {category} -- region to press to enter numbers", "buttons of the {category}",
                                  "Where do you type the numbers on the {category}?"),
    (("alarm clock",), "button"): ("snooze button of the {category} -- region to press", "button on top of the {category} -- region to hit in the morning",
                                   "Where do you press to stop the {category} ringing?"),
    (("camera",), "button"): ("shutter button of the {category} -- region to press to take the picture", "shutter of the {category}",
                              "Where do you press to take a photo with the {category}?"),
    (("camera",), "lens"): ("lens of the {category} -- region to point at the subject", "lens of the {category} -- glass region to keep clean",
                            "Which part of the {category} faces what you photograph?"),
    (("tape measure",), "button"): ("lock of the {category} -- region to press to hold the tape", "lock button of the {category}",
                                    "Which part of the {category} stops the tape from going back in?"),
    (("pen", "pencil", "marker", "crayon"), "tip"): ("tip of the {category} -- region that writes", "point of the {category} -- region to put on the paper",
                                                     "Which end of the {category} writes?"),
    (("pen", "marker", "glue stick"), "cap"): ("cap of the {category} -- region to pull off", "cap of the {category} -- region to put back on",
                                               "Which part of the {category} comes off before use?"),
    (("tongs",), "tip"): ("tips of the {category} -- region to grab food with", "pincers of the {category}",
                          "Which end of the {category} picks up the food?"),
    (("drill",), "tip"): ("bit of the {category} -- region that bores the hole", "drill bit of the {category}",
                          "Which part of the {category} goes into the wall?"),
    (("tape measure",), "tip"): ("hook of the {category} -- region to pull the tape out", "end of the tape of the {category} -- region to hook on an edge",
                                 "Where do you pull the tape from the {category}?"),
    (("glasses", "spectacles"), "frame"): ("frame of the {category} -- region to hold", "arms of the {category} -- region that rests on the ears",
                                           "Where do you take hold of the {category} to put them on?"),
    (("glasses", "spectacles"), "lens"): ("lenses of the {category} -- region to look through", "lenses of the {category} -- region to wipe clean",
                                          "Which part of the {category} do you see through?"),
    (("shoe", "boot"), "opening"): ("opening of the {category} -- region to put the foot in", "collar of the {category} -- where the foot slips in",
                                    "Where does your foot go into the {category}?"),
    (("toaster",), "lever"): ("lever of the {category} -- region to push down to start toasting", "lever of the {category} -- region to press down",
                              "What do you push down to toast on the {category}?"),
    (("cutting board", "chopping board"), "surface"): ("surface of the {category} -- region to chop on",
                                                       "top of the {category} -- region to put food on to cut",
                                                       "Where do you cut vegetables on the {category}?"),
    (("table", "desk"), "surface"): ("top of the {category} -- region to place things on", "tabletop of the {category} -- region to put plates on",
                                     "Where do you set things down on the {category}?"),
    (("tray",), "surface"): ("surface of the {category} -- region that supports the cups", "bottom of the {category} -- region to set things on",
                             "support of the {category} -- region to put plates on", "Where do the cups go on the {category}?"),
    (("grater",), "surface"): ("grating surface of the {category} -- region to rub food against", "sharp side of the {category}",
                               "Where do you rub the cheese on the {category}?"),
    (("rolling pin",), "handle"): ("handles of the {category} -- region to hold while rolling", "ends of the {category} -- where the hands go",
                                   "Where do you hold the {category}?"),
    (("rolling pin",), "body"): ("roller of the {category} -- region that flattens the dough", "barrel of the {category}",
                                 "Which part of the {category} rolls over the dough?"),
    (("trash can", "bin"), "body"): ("outside of the {category} -- region to grasp and drag it", "side of the {category} -- region to hold",
                                     "Where do you take hold of the {category} to move it?"),
    (("dustpan",), "edge"): ("front edge of the {category} -- region to sweep dirt onto", "lip of the {category} -- region to set flat on the floor",
                             "Where do you sweep the crumbs into the {category}?"),
    (("dustpan",), "inside"): ("pan of the {category} -- region that holds the dirt", "inside of the {category} -- region the dust collects in",
                               "Where does the swept-up dirt end up in the {category}?"),
    (("colander",), "inside"): ("inside of the {category} -- region to put pasta in to drain", "bowl of the {category} -- region to rinse food in",
                                "Where do the vegetables go to be rinsed in the {category}?"),
    (("trash can", "bin"), "inside"): ("inside of the {category} -- region to throw rubbish into", "inside of the {category} -- region that holds the bag",
                                       "Where does the rubbish go in the {category}?"),
    (("laundry basket",), "inside"): ("inside of the {category} -- region to put dirty clothes in", "inside of the {category} -- region to fill",
                                      "Where do the clothes go in the {category}?"),
    (("trash can", "bin"), "lid"): ("lid of the {category} -- region to lift to throw things away", "lid of the {category} -- region to open",
                                    "Which part of the {category} opens for rubbish?"),
    (("vase",), "rim"): ("rim of the {category} -- region to put the flower stems through", "rim of the {category} -- the top edge",
                         "Where do the flowers go into the {category}?"),
    (("pencil holder",), "rim"): ("rim of the {category} -- the top edge", "rim of the {category} -- region to grasp and carry"),
    (("watering can",), "spout"): ("spout of the {category} -- region the water pours from", "rose of the {category} -- region that sprinkles",
                                   "Which part of the {category} should point at the plant?"),
    (("coffee maker",), "lid"): ("lid of the {category} -- region to lift to add water and coffee", "top of the {category} -- region to open",
                                 "Where do you open the {category} to fill it?"),
    (("backpack", "handbag", "bag", "lunch box"), "handle"): ("handle of the {category} -- region to grasp and carry",
                                                            "carry handle of the {category}", "Where do you pick up the {category} to carry it?"),
    (("umbrella",), "handle"): ("handle of the {category} -- region to hold it up", "crook of the {category} -- region to hang it by",
                                "Where do you hold the {category} in the rain?"),
    (("hair dryer", "drill"), "handle"): ("handle of the {category} -- region to grip and aim", "pistol grip of the {category}",
                                          "Where does the hand hold the {category}?"),
    (("hair dryer",), "nozzle"): ("nozzle of the {category} -- region to aim at the hair", "nozzle of the {category} -- where the hot air comes out",
                                  "Which end of the {category} blows the air?"),
    (("salt shaker",), "cap"): ("top of the {category} -- region the salt comes out of", "the perforated cap of the {category}",
                                "Which part of the {category} do you shake the salt through?"),
    (("pepper grinder", "pepper mill"), "knob"): ("top of the {category} -- region to twist to grind", "crank of the {category} -- region to turn",
                                                  "Which part of the {category} do you twist to grind pepper?"),
    (("mug", "cup", "teapot", "pitcher", "jug", "kettle"), "handle"): (
        "handle of the {category} -- region to grasp and lift", "grip of the {category} -- loop to hold",
        "loop of the {category} -- where the fingers go", "handle of the {category} -- region to hold",
        "Where do you hold the {category} so that it does not burn your hand?"),
    (("door",), "door"): ("panel of the {category} -- region to push open",),
    (("drawer",), "drawer"): ("front of the {category} -- region to push closed", "front panel of the {category} -- region to push shut"),
    (("lever",), "lever"): ("arm of the {category} -- region to push or pull",),
    (("doorknob",), "knob"): ("round grip of the {category} -- region to grip and turn",),
    (("press",), "handle"): ("handle of the {category} -- region to push down",),
    (OPENS, "handle"): ("handle of the {category} -- region to grasp and pull open",
                        "handle of the {category} -- region to pull", "the {category}'s pull -- where to grab to open it",
                        "Where do you grab the {category} to open it?"),
    (OPENS, "door"): ("door of the {category} -- region to swing open", "door of the {category} -- region to push closed",
                      "Which part of the {category} swings open?"),
    (("faucet", "tap"), "handle"): ("handle of the {category} -- region to turn the water on",
                                    "lever of the {category} -- region to move to change the water",
                                    "Which part of the {category} do you turn for water?"),
    (("faucet", "tap"), "head"): ("spout of the {category} -- region where the water comes out",),
    (("faucet", "tap"), "spout"): ("spout of the {category} -- region where the water comes out",
                                   "spout of the {category} -- region to hold a glass under",
                                   "Where does the water leave the {category}?"),
    (("scissors", "shears"), "handle"): ("finger loops of the {category} -- region to hold and squeeze",
                                         "loops of the {category} -- region to put fingers through",
                                         "Where do the fingers go on the {category}?"),
    (("laptop",), "top"): ("screen of the {category} -- region to lift open",),
    (FOOD, "inside"): ("inside of the {category} -- region to fill with food", "inside of the {category} -- region to cook in",
                       "the inside of the {category} -- where the food goes", "the inside of the {category} -- region that holds food",
                       "Which part of the {category} holds the food?"),
    (DRINK, "inside"): ("inside of the {category} -- region to pour liquid into",
                        "inside of the {category} -- region that holds the drink",
                        "the inside of the {category} -- where the liquid goes", "the inside of the {category} -- region that contains the drink",
                        "Which part of the {category} holds the drink?"),
    (("sink", "basin"), "inside"): ("basin of the {category} -- region to wash dishes in",
                                    "inside of the {category} -- region that catches the water",
                                    "Where does the water collect in the {category}?"),
    (("vase",), "inside"): ("inside of the {category} -- region to put flowers in",),
    (("pencil holder",), "inside"): ("opening of the {category} -- region to put pens and pencils into",
                                     "inside of the {category} -- region where the pencils stand",
                                     "Where do the pens go in the {category}?"),
    (FOOD + ("jug", "pitcher"), "rim"): ("rim of the {category} -- region to pour from",
                                         "edge of the {category} -- region to pour over"),
    (BOXES, "rim"): ("rim of the {category} -- region to grasp and carry",),
    (("cup", "glass", "tumbler", "goblet", "beaker", "vase", "jar"), "outside"):
        ("outside of the {category} -- region to grasp and hold",),
    (("bottle", "flask", "can", "jar"), "body"): ("body of the {category} -- region to grasp and hold",
                                                   "body of the {category} -- region to wrap a hand around",
                                                   "Where do you hold the {category} to carry it?"),
    (("apple", "orange", "banana", "lemon", "pear", "fruit"), "body"): ("the {category} -- region to grasp and pick up",
                                                                         "body of the {category} -- region to hold",
                                                                         "Where do you take hold of the {category}?"),
    (("can", "tin"), "lid"): ("lid of the {category} -- region to pull open", "top of the {category} -- region to open"),
    (("plate", "saucer", "platter"), "surface"): ("surface of the {category} -- region to put food on",
                                                  "top of the {category} -- region to serve food on",
                                                  "surface of the {category} -- region that supports the food", "support surface of the {category}",
                                                  "Where does the food go on the {category}?"),
    (("toothbrush",), "head"): ("bristle head of the {category} -- region to brush the teeth with",
                                "bristles of the {category} -- region to put toothpaste on"),
    (("flashlight", "torch"), "head"): ("head of the {category} -- region to point at what needs light", "the lit end of the {category}",
                                        "Which end of the {category} shines?"),
    (("spoon", "ladle"), "head"): ("bowl of the {category} -- region to scoop with", "bowl of the {category} -- region to hold soup",
                                   "head of the {category} -- region that scoops", "scoop of the {category}",
                                   "Which part of the {category} scoops?", "Which end of the {category} scoops up food?"),
    (("spatula", "turner"), "head"): ("blade of the {category} -- region to flip food with", "flat end of the {category} -- region to slide under food",
                                      "head of the {category} -- region that lifts food", "Which part of the {category} goes under the food?",
                                      "Which part of the {category} slides under a pancake?"),
    (("screwdriver",), "tip"): ("tip of the {category} -- region to fit into the screw",
                                "shaft of the {category} -- region that turns the screw"),
    (("potted", "plant"), "pot"): ("pot of the {category} -- region to grasp and carry", "flower pot of the {category} -- region to lift"),
}


class Function(NamedTuple):
    """What an object is for: the part that answers for the whole object, verb phrases of its uses
    ("type text"), questions of its own and other names people give it."""

    part: str
    uses: tuple[str, ...]
    asks: tuple[str, ...] = ()
    names: tuple[str, ...] = ()


# Object-level questions: asked of each use in turn, the template of the first one leads.
USE_ASKS = ("What can be used to {use}?", "What can I use to {use}?", "Which object would you use to {use}?",
            "What do you need to {use}?")
# category phrase -> what it is for (matched as CATEGORY_TASKS' phrases are).
FUNCTIONS = {
    "mug": Function("body", ("drink hot coffee from", "hold a hot drink"), ("What would you pour tea into to drink it?",),
                    ("coffee mug",)),
    "cup": Function("body", ("sip tea from", "serve a hot drink on a saucer"), names=("teacup",)),
    "glass": Function("body", ("drink water from", "pour a cold drink into"), names=("tumbler",)),
    "wine glass": Function("body", ("serve wine in", "make a toast with"), names=("goblet",)),
    "bowl": Function("body", ("eat cereal from", "serve soup in")),
    "plate": Function("surface", ("serve a meal on", "put a slice of cake on"), names=("dish",)),
    "bottle": Function("body", ("keep a drink sealed", "pour juice from")),
    "can": Function("body", ("store soup or beans", "keep food preserved"), names=("tin",)),
    "jar": Function("body", ("store jam in", "keep cookies fresh")),
    "pan": Function("body", ("fry an egg", "cook pancakes"), names=("frying pan", "skillet")),
    "pot": Function("body", ("boil pasta", "cook a stew"), names=("saucepan", "cooking pot")),
    "kettle": Function("body", ("boil water", "heat water for tea")),
    "teapot": Function("body", ("brew tea", "pour tea for guests")),
    "pitcher": Function("body", ("serve lemonade", "pour water for the table"), names=("jug",)),
    "bucket": Function("body", ("carry water", "hold water for mopping"), names=("pail",)),
    "knife": Function("handle", ("cut bread", "slice vegetables")),
    "spatula": Function("handle", ("flip a pancake", "turn burgers in a pan"), names=("turner",)),
    "spoon": Function("handle", ("stir coffee", "eat soup with")),
    "ladle": Function("handle", ("serve soup from a pot", "scoop broth into bowls")),
    "fork": Function("handle", ("eat spaghetti", "spear a piece of food")),
    "hammer": Function("handle", ("drive a nail into wood", "knock in a nail"), ("What tool do you swing to pound nails?",)),
    "screwdriver": Function("handle", ("tighten a screw", "loosen screws")),
    "scissors": Function("handle", ("cut paper", "snip a piece of string")),
    "toothbrush": Function("handle", ("brush my teeth", "clean my teeth after breakfast")),
    "cabinet": Function("door", ("store dishes out of sight", "keep things behind a closed door"), names=("cupboard",)),
    "drawer": Function("drawer", ("store folded clothes", "tuck small things away"), names=("chest of drawers", "dresser")),
    "microwave": Function("door", ("heat up leftovers", "warm food quickly"), names=("microwave oven",)),
    "fridge": Function("door", ("keep food cold", "chill drinks"), names=("refrigerator",)),
    "faucet": Function("handle", ("get running water", "fill a glass with water"), names=("tap",)),
    "sink": Function("inside", ("wash the dishes", "rinse vegetables under water")),
    "laptop": Function("body", ("work on the go", "browse the internet"), names=("notebook computer",)),
    "potted plant": Function("leaves", ("brighten a room with greenery", "add something green to the windowsill"), names=("houseplant",)),
    "carrot": Function("root", ("feed a rabbit", "add a crunchy vegetable to a salad")),
    "apple": Function("body", ("eat as a crunchy snack", "bake a fruit pie")),
    "orange": Function("body", ("squeeze fresh juice", "peel and eat a citrus snack")),
    "banana": Function("body", ("eat a quick snack that you peel", "slice onto breakfast cereal")),
    "box": Function("body", ("pack things to move house", "store odds and ends"), names=("carton",)),
    "book": Function("body", ("read a story", "learn about a subject")),
    "tablet": Function("body", ("watch videos on the couch", "read an e-book")),
    "toy": Function("body", ("keep a child busy", "play with on the floor")),
    "towel": Function("body", ("dry my hands", "wipe up a spill"), names=("cloth",)),
    "computer mouse": Function("body", ("click on things on a computer screen", "move the pointer around"),
                               ("What device can be clicked to select items on a screen?",), ("mouse",)),
    "keyboard": Function("keys", ("type text", "write an email"), ("What has rows of keys for typing?",), ("computer keyboard",)),
    "remote control": Function("body", ("change the TV channel", "turn up the volume on the television"),
                               ("What can I point at the TV to switch it off?",), ("remote", "TV remote")),
    "game controller": Function("body", ("play video games", "steer a character in a game"), names=("gamepad",)),
    "headphones": Function("ear cup", ("listen to music privately", "hear a podcast without disturbing others"),
                           ("What do you wear over your ears to listen to music?",), ("headset",)),
    "phone": Function("body", ("call a friend", "send a text message"), names=("smartphone", "mobile phone")),
    "calculator": Function("body", ("add up numbers", "do arithmetic quickly")),
    "stapler": Function("top", ("fasten sheets of paper together", "staple pages")),
    "tape dispenser": Function("body", ("tear off a piece of sticky tape", "tape a note to the wall")),
    "notebook": Function("body", ("take notes in class", "jot down ideas"), names=("notepad",)),
    "pen": Function("body", ("sign a document", "write in ink"), names=("ballpoint pen",)),
    "pencil": Function("body", ("sketch a drawing", "write something you can erase later")),
    "pencil holder": Function("inside", ("keep pens and pencils upright on a desk", "put a pen away"), names=("pen holder", "pen cup")),
    "marker": Function("body", ("draw thick colourful lines", "label a box"), names=("felt-tip pen",)),
    "glue stick": Function("body", ("stick paper together", "glue a picture into a scrapbook")),
    "ruler": Function("body", ("measure a short length", "draw a straight line")),
    "eraser": Function("body", ("rub out pencil marks", "fix a pencil mistake"), names=("rubber",)),
    "desk lamp": Function("shade", ("light up a desk", "read at night"), ("What can be switched on so I can see my homework?",)),
    "lamp": Function("shade", ("light a dark corner of the room", "give the living room a soft light"), names=("table lamp",)),
    "clock": Function("face", ("check the time", "see what time it is from across the room")),
    "alarm clock": Function("face", ("wake up on time", "set an alarm for the morning")),
    "picture frame": Function("picture", ("display a family photo", "show a favourite picture on a shelf"), names=("photo frame",)),
    "power strip": Function("body", ("plug in several devices at once", "get more sockets near the desk"), names=("extension lead",)),
    "flashlight": Function("body", ("see in the dark", "light the way during a power cut"), names=("torch",)),
    "backpack": Function("body", ("carry books to school", "pack things for a hike"), names=("rucksack", "school bag")),
    "handbag": Function("body", ("carry my wallet and keys", "hold a few personal things when going out"), names=("purse",)),
    "shoe": Function("body", ("protect my feet when walking", "wear on my foot outside"), names=("sneaker",)),
    "hat": Function("body", ("keep the sun off my head", "keep my head warm"), names=("cap",)),
    "glasses": Function("frame", ("see small print better", "correct blurry vision"), names=("spectacles", "eyeglasses")),
    "umbrella": Function("handle", ("stay dry in the rain", "keep the rain off")),
    "wallet": Function("body", ("keep cash and cards", "carry bank cards")),
    "cutting board": Function("surface", ("chop vegetables on", "slice bread without scratching the counter"), names=("chopping board",)),
    "rolling pin": Function("body", ("roll out dough", "flatten pastry")),
    "whisk": Function("handle", ("beat eggs", "whip cream")),
    "tongs": Function("handle", ("pick up hot food", "turn sausages on a grill")),
    "peeler": Function("handle", ("peel potatoes", "take the skin off a carrot")),
    "grater": Function("surface", ("grate cheese", "shred carrots")),
    "colander": Function("body", ("drain pasta", "rinse berries"), names=("strainer",)),
    "salt shaker": Function("body", ("salt my food", "sprinkle salt on fries")),
    "pepper grinder": Function("body", ("grind fresh pepper", "season a steak with pepper"), names=("pepper mill",)),
    "tray": Function("surface", ("carry several cups at once", "serve breakfast in bed")),
    "toaster": Function("body", ("toast bread", "make crispy toast"), ("What makes bread brown and crunchy in the morning?",)),
    "blender": Function("body", ("make a smoothie", "blend soup until smooth")),
    "coffee maker": Function("body", ("brew a pot of coffee", "make coffee in the morning"), names=("coffee machine",)),
    "wok": Function("body", ("stir-fry vegetables", "cook fried rice")),
    "sponge": Function("body", ("scrub a dirty plate", "wipe down the counter")),
    "soap dispenser": Function("body", ("get liquid soap to wash my hands", "dispense hand soap")),
    "spray bottle": Function("body", ("mist the plants", "spray cleaner on a window"), names=("spray",)),
    "toothpaste": Function("tube", ("put paste on a toothbrush", "freshen my breath when brushing"), names=("toothpaste tube",)),
    "soap bar": Function("body", ("wash my hands", "lather up in the shower"), names=("soap", "bar of soap")),
    "comb": Function("handle", ("comb my hair neatly", "make a neat parting")),
    "hairbrush": Function("handle", ("brush my hair", "smooth out tangled hair")),
    "razor": Function("handle", ("shave my face", "shave off stubble")),
    "hair dryer": Function("handle", ("dry my hair", "blow warm air on wet hair"), names=("blow dryer",)),
    "broom": Function("handle", ("sweep the floor", "sweep up crumbs"), ("What can I use to get dust off the kitchen floor?",)),
    "dustpan": Function("handle", ("collect swept-up dirt", "scoop up crumbs from the floor")),
    "scrub brush": Function("handle", ("scrub a dirty floor", "scrub grime off the tiles")),
    "mop": Function("handle", ("mop the floor", "clean a wet floor")),
    "trash can": Function("body", ("throw away rubbish", "get rid of an empty wrapper"), names=("bin", "garbage can")),
    "laundry basket": Function("body", ("carry dirty clothes to the washing machine", "collect laundry"), names=("hamper",)),
    "basket": Function("body", ("gather fruit", "carry a picnic")),
    "watering can": Function("handle", ("water the plants", "give the flowers a drink")),
    "wrench": Function("handle", ("tighten a bolt", "loosen a nut"), names=("spanner",)),
    "pliers": Function("handle", ("grip a small nail", "bend a piece of wire")),
    "saw": Function("handle", ("cut a piece of wood", "saw a plank in half")),
    "drill": Function("handle", ("drill a hole in the wall", "drive in screws quickly"), names=("power drill",)),
    "tape measure": Function("body", ("measure the width of a room", "measure a long distance")),
    "paint brush": Function("handle", ("paint a wall", "brush paint onto a canvas")),
    "chair": Function("seat", ("sit at the dining table", "sit down and rest")),
    "stool": Function("seat", ("sit at a kitchen counter", "stand on to reach a high shelf")),
    "table": Function("surface", ("eat dinner at", "put my drink down on"), names=("side table",)),
    "shelf": Function("shelf", ("store books", "display ornaments"), names=("bookshelf", "bookcase")),
    "pillow": Function("body", ("rest my head on in bed", "sleep comfortably"), names=("cushion",)),
    "door": Function("door", ("leave the room", "get into the next room")),
    "window": Function("window", ("let fresh air in", "look outside")),
    "vase": Function("body", ("display flowers", "hold a bouquet")),
    "candle": Function("body", ("make soft light at dinner", "make the room smell nice")),
    "ball": Function("body", ("play catch", "kick around in the garden")),
    "toy block": Function("body", ("build a tower", "stack up for fun"), names=("building block",)),
    "teddy bear": Function("body", ("cuddle at bedtime", "comfort a child"), names=("plush toy", "stuffed animal")),
    "toy car": Function("body", ("race across the floor", "play at driving")),
    "dice": Function("body", ("play a board game", "roll a random number"), names=("die",)),
    "rubber duck": Function("body", ("play with in the bath", "float in the bathtub")),
    "lemon": Function("body", ("add a sour taste to a drink", "make lemonade")),
    "pear": Function("body", ("eat a juicy soft fruit", "add sweet fruit to a salad")),
    "tomato": Function("body", ("make a fresh salad", "cook pasta sauce")),
    "potato": Function("body", ("make mashed potatoes", "make chips")),
    "onion": Function("body", ("flavour a stew", "make onion rings")),
    "egg": Function("body", ("make an omelette", "fry for breakfast")),
    "bread": Function("body", ("make a sandwich", "eat with butter"), names=("loaf of bread",)),
    "soda can": Function("body", ("drink a fizzy drink", "quench my thirst with soda"), names=("can of soda",)),
    "juice box": Function("body", ("give a child a drink", "pack a drink for lunch")),
    "milk carton": Function("body", ("pour milk on cereal", "add milk to coffee")),
    "water bottle": Function("body", ("carry water on a walk", "stay hydrated at the gym")),
    "lunch box": Function("body", ("pack a lunch for school", "carry a sandwich to work")),
    "tissue box": Function("body", ("blow my nose", "get a tissue")),
    "clipboard": Function("body", ("write on while standing", "hold papers while filling in a form")),
    "speaker": Function("body", ("play music out loud", "listen to music in the room"), names=("bluetooth speaker",)),
    "camera": Function("body", ("take a photo", "film a video"), ("What can I use to capture a holiday snapshot?",)),
    "toilet paper": Function("body", ("wipe after using the toilet", "restock the bathroom"), names=("toilet roll",)),
}


def _best(keys, category: str):
    """The key (a tuple of phrases, or one phrase) whose phrase matches the most words of `category`, or None.

    A phrase matches when its words appear in a row among the category's words."""
    words = category.lower().split()
    best, score = None, 0
    for key in keys:
        for phrase in (key,) if isinstance(key, str) else key:
            n = len(phrase.split())
            if n > score and any(words[i:i + n] == phrase.split() for i in range(len(words) - n + 1)):
                best, score = key, n
    return best


def function_of(category: str) -> Function | None:
    """What an object of `category` is for (None for a category FUNCTIONS does not know)."""
    key = _best(FUNCTIONS, category)
    return FUNCTIONS[key] if key else None


def function_phrasings(function: Function, category: str) -> list[str]:
    """The object-level phrasings: the template, the names alone, a question per use, its own questions."""
    offset = len(category)
    return ([f"the {category} -- object to {function.uses[0]}", f"the {category}", *(f"the {n}" for n in function.names)]
            + [USE_ASKS[(i + offset) % len(USE_ASKS)].format(use=use) for i, use in enumerate(function.uses)] + list(function.asks))


def phrasings(part: str, category: str) -> tuple[str, ...]:
    """Every phrasing of the task of `part` on an object of `category` (empty if the part has none): the
    part's own (CATEGORY_TASKS, else TASKS), then, on the part that answers for the object, what it is for."""
    key = _best([cats for cats, p in CATEGORY_TASKS if p == part], category)
    own = [o.format(category=category) for o in (CATEGORY_TASKS[(key, part)] if key else TASKS.get(part, ()))]
    function = function_of(category)
    if function and function.part == part:
        own += [t for t in function_phrasings(function, category) if t not in own]
    return tuple(own)


def task_for(part: str, category: str) -> str | None:
    """The instruction template of `part` on an object of `category` (None if the part has none)."""
    options = phrasings(part, category)
    return options[0] if options else None


class PartsProvider:
    """Instructions from part names, regions by overlap; see the module docstring.

    `min_points`: a part needs at least this many points in the cloud to get an instruction.
    `phrasings`: how many phrasings of each part's task to propose (default 1, the template).
    """

    name = "parts"

    def __init__(self, min_points: int = 20, phrasings: int = 1):
        self.min_points, self.phrasings = int(min_points), int(phrasings)
        if self.min_points < 1:
            raise ConfigError("parts: min_points must be at least 1")
        if self.phrasings < 1:
            raise ConfigError("parts: phrasings must be at least 1")

    def instructions(self, category: str, part: str) -> list[str]:
        """Every phrasing of the task of `part` on a `category` (empty when the part has no task)."""
        return list(phrasings(part, category))

    def skip_reason(self, asset, parts: list[str]) -> str | None:
        if not parts:
            return "parts: the asset is not split into named parts (and no geometric part rule fits its category)"
        if not any(task_for(p, asset.category) for p in parts):
            return f"parts: no task template for its parts ({', '.join(parts)})"
        return None

    def propose(self, request) -> dict[str, str]:
        if request.point_parts is None or request.point_regions is None or not request.parts:
            raise ProviderError("parts: the request carries no part labels")
        answer = {}
        regions = request.point_regions
        for index, part in enumerate(request.parts):
            options = phrasings(part, request.category)[:self.phrasings]
            in_part = request.point_parts == index
            if not options or in_part.sum() < self.min_points:
                continue
            best, best_iou = None, 0.0
            for region in np.unique(regions):
                in_region = regions == region
                iou = (in_part & in_region).sum() / (in_part | in_region).sum()
                if iou > best_iou:
                    best, best_iou = int(region), float(iou)
            if best is not None:
                answer.update({instruction: request.colours[best] for instruction in options})
        if not answer:
            raise ProviderError("parts: no part with a task template is visible in the point cloud")
        return answer

    def target_part(self, instruction: str, request) -> str | None:
        """The part an instruction of this provider names."""
        for part in request.parts:
            if instruction in phrasings(part, request.category):
                return part
        return None


@hookimpl
def uad_lite_vlm_providers():
    return [PartsProvider]
